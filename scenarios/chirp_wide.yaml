name: chirp_wide
description: >
  Extension of paper Fig. 10: the same load-fixed 2-DOF loop swept by a
  logarithmic chirp from 0.2 to 50 Hz, so that the -3 dB point of tau_L/tau_ref
  (theory: G1, 12.2 Hz with -85 deg) is measured inside the excited band, not
  extrapolated. The amplitude is 0.01 N.m: C1's high-frequency gain is about
  2000 rad/s per N.m, so 0.033 N.m would drive omega_d into the +-50 rad/s
  saturation at the top of the sweep and the loop would not be linear.

time: {start: 0.0, stop: 21.0, step: 0.001}

instances:
  controller:
    fmu: SeaController
    parameters: {mode: 0, structure: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    parameters: {load_mode: 0}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  controller.tau_ref: {kind: chirp, amplitude: 0.01, f0: 0.2, f1: 50.0, duration: 20.0,
                       method: logarithmic, start: 0.5}

record: [controller.tau_ref, plant.tau_L, controller.omega_d, plant.omega_cmd]

metrics:
  - {kind: frf, name: frf, input: controller.tau_ref, output: plant.tau_L,
     f_min: 0.2, f_max: 40.0, method: etfe, theory: controller}
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d}
