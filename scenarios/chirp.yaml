name: chirp
description: >
  Paper Fig. 10 (Zou et al., Section IV-B, second experiment): load fixed, the
  torque reference is a linear chirp from 0 to 5 Hz of 0.033 N.m with the 2-DOF
  controller. The frequency response tau_L/tau_ref is estimated from the record
  (ratio of FFTs) and drawn against the theoretical G1 = (b/b(0)) d_rho(0)/d_rho
  of the controller's own design. G1's -3 dB point (12.2 Hz) lies beyond 5 Hz,
  so this scenario reports no bandwidth; chirp_wide.yaml measures it.

time: {start: 0.0, stop: 11.0, step: 0.001}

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

sources:            # 10 s sweep from t = 0.5 s, then 0.5 s at rest for the response to settle
  controller.tau_ref: {kind: chirp, amplitude: 0.033, f0: 0.0, f1: 5.0, duration: 10.0,
                       method: linear, start: 0.5}

record: [controller.tau_ref, plant.tau_L, controller.omega_d, plant.omega_cmd]

metrics:
  - {kind: frf, name: frf, input: controller.tau_ref, output: plant.tau_L,
     f_min: 0.1, f_max: 5.0, method: etfe, theory: controller}
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d}
