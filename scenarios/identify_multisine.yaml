name: identify_multisine
description: >
  Excitation for identification, the multisine variant of identify_chirp.yaml: the
  load is fixed and the 2-DOF torque loop tracks twelve sines, log-spaced from 0.2
  to 20 Hz on the 0.1 Hz grid (whole periods in the 10 s after the start), each
  starting at zero. Same records and variants as identify_chirp.yaml ("noisy": the
  Fig. 9 sensor noise, variance 0.01 N.m^2; "clean": none).

  Safe amplitudes, computed from the model's gains (tests/ident/test_identify.py
  recomputes them): tone k has a_k = 0.5 omega_max / 12 / g_k, rounded down to
  0.1 mN.m, with g_k the largest gain of omega_d/tau_ref = C1/(1 + P e^(-s T_d) C2)
  at f_k over every plant with J_A, b_f, K_pv, K_iv within +-40 % of Table 1 and
  T_d from 0 to 3 ms. Whatever the phases, |omega_d| <= sum a_k g_k = 24.7 rad/s
  (half of omega_max) and the torque <= sum a_k |tau_L/tau_ref|_max = 0.23 N.m,
  inside the springs' linear range (0.457 N.m).

  Against the rig: set instances.plant.fmu to the bridge (SeaPlantBridge, or its
  path); the plant parameters are then ignored and the noise is the rig's.

time: {start: 0.0, stop: 10.5, step: 0.001}

instances:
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

sources:
  controller.tau_ref:
    kind: sum
    terms:
      - {kind: sine, amplitude: 0.0774, frequency: 0.2, start: 0.5}
      - {kind: sine, amplitude: 0.0516, frequency: 0.3, start: 0.5}
      - {kind: sine, amplitude: 0.0311, frequency: 0.5, start: 0.5}
      - {kind: sine, amplitude: 0.0223, frequency: 0.7, start: 0.5}
      - {kind: sine, amplitude: 0.0143, frequency: 1.1, start: 0.5}
      - {kind: sine, amplitude: 0.0100, frequency: 1.6, start: 0.5}
      - {kind: sine, amplitude: 0.0067, frequency: 2.5, start: 0.5}
      - {kind: sine, amplitude: 0.0047, frequency: 3.8, start: 0.5}
      - {kind: sine, amplitude: 0.0032, frequency: 5.7, start: 0.5}
      - {kind: sine, amplitude: 0.0020, frequency: 8.7, start: 0.5}
      - {kind: sine, amplitude: 0.0013, frequency: 13.2, start: 0.5}
      - {kind: sine, amplitude: 0.0011, frequency: 20.0, start: 0.5}

record: [plant.omega_d, plant.omega_cmd, plant.tau_L_meas, plant.tau_L, plant.phi_A,
         plant.omega_A, controller.tau_ref]

variants:
  noisy: {plant.noise_variance: 0.01}
  clean: {plant.noise_variance: 0.0}

metrics:             # the excitation is safe: time and share of the command at omega_max (0)
  - {kind: saturation, name: saturation, signal: plant.omega_d, limit: plant.omega_max}
  # tracking is not the aim here; its plots show the record
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: plant.omega_d}
