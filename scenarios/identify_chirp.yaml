name: identify_chirp
description: >
  Excitation for identification (sea-fmu identify, docs/identification.md): the load
  is fixed and the 2-DOF torque loop (designed for Table 1) tracks a 10 s linear
  chirp from 0 to 20 Hz; the record holds what the identification needs, the
  plant's input omega_d (the command held over each step), omega_cmd (to see a
  saturation), tau_L_meas (the sensor), phi_A and omega_A (the winch), tau_L (the
  true torque, where the plant model gives it) and tau_ref (the instrument of the
  nonparametric FRF). Variant "noisy" has the Fig. 9 sensor noise (variance 0.01
  N.m^2 on tau_L_meas, fed back), "clean" none.

  Safe amplitude, computed from the model's gains (tests/ident/test_identify.py
  recomputes it): the command is omega_d = C1/(1 + P e^(-s T_d) C2) tau_ref. Its
  largest gain up to 20 Hz, over every plant with J_A, b_f, K_pv, K_iv within
  +-40 % of Table 1 and T_d from 0 to 3 ms, is 1860 rad/s per N.m (C1's high-
  frequency gain; the loop hardly changes it); 0.015 N.m keeps |omega_d| below
  0.6 omega_max = 30 rad/s (margin for the sweep's transients and the noise the
  loop feeds back, 0.02 rad/s RMS), and the torque, at most 1.45 x 0.015 N.m,
  far inside the springs' linear range K_s x 68.5 mm / r = 0.457 N.m (a cable
  slack, a spring at its stop beyond).

  Against the rig: set instances.plant.fmu to the bridge (SeaPlantBridge, or its
  path); the plant parameters below are then ignored by the bridge and the noise
  is the rig's (sea-fmu rig --noise-variance 0.01), so both variants record the
  same rig.

time: {start: 0.0, stop: 11.0, step: 0.001}

instances:            # the controller is declared first: it runs first in each step
  controller:
    fmu: SeaController
    parameters: {mode: 0, structure: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant     # <- or SeaPlantBridge (the rig)
    parameters: {load_mode: 0, seed: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:            # at rest 0.5 s, the 10 s sweep, at rest 0.5 s (the response settles)
  controller.tau_ref: {kind: chirp, amplitude: 0.015, f0: 0.0, f1: 20.0, duration: 10.0,
                       method: linear, start: 0.5}

record: [plant.omega_d, plant.omega_cmd, plant.tau_L_meas, plant.tau_L, plant.phi_A,
         plant.omega_A, controller.tau_ref]

variants:
  noisy: {plant.noise_variance: 0.01}
  clean: {plant.noise_variance: 0.0}

metrics:             # the excitation is safe: time and share of the command at omega_max (0)
  - {kind: saturation, name: saturation, signal: plant.omega_d, limit: plant.omega_max}
  # tracking is not the aim here (the chirp goes past G1's 12 Hz); its plots show the record
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: plant.omega_d}
