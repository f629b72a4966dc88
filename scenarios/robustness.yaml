name: robustness
description: >
  Model mismatch on the paper's Fig. 9 loop (Zou et al., Section IV-B): the load
  is fixed, the torque reference is a 0.033 N.m sine at 2 Hz and white Gaussian
  noise of variance 0.01 N.m^2 is added to the torque feedback. The plant and the
  controller are separate instances, so this sweep perturbs the *plant's* J_A,
  b_f, K_s, K_pv and K_iv by +-20 % (Latin hypercube, 512 samples) while the
  controller keeps the nominal design of Table 1: the question is how the H2 2-DOF
  design (rho = 0.0005, lam = k = 1) and the PI baseline 204 + 111/s hold up when
  the real actuator is not the one they were designed for. Each sample runs both
  variants with the same sensor-noise seed (derived from the sweep seed and the
  sample index). Run as a plain scenario it is the nominal sample
  (load_fixed_sine with native FMUs); `sea-fmu sweep scenarios/robustness.yaml`
  runs the sweep. Saturation: the controller clips its command omega_d at
  +-omega_max; the saturation metric measures the time [s] and the fraction of the
  window it spends there, against the controller's own omega_max parameter.

time: {start: 0.0, stop: 5.0, step: 0.001}

instances:            # the controller is declared first: it runs first in each step
  controller:
    fmu: SeaController
    native: true
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    native: true
    parameters: {load_mode: 0, noise_variance: 0.01, seed: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}

coupling: gauss-seidel

record: [controller.tau_ref, plant.tau_L, controller.omega_d, plant.omega_cmd]

variants:
  two_dof: {controller.structure: 0}
  pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}

metrics:
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d, after: 1.0}
  # noise on the command (paper Fig. 9b/c)
  - {kind: noise, name: command_noise, signal: controller.omega_d, frequency: 2.0, after: 1.0}
  # noise left on the true torque once the 2 Hz response is removed
  - {kind: noise, name: torque_noise, signal: plant.tau_L, frequency: 2.0, after: 1.0}
  # time the command spends at the controller's limit
  - {kind: saturation, name: saturation, signal: controller.omega_d,
     limit: controller.omega_max, after: 1.0}

sweep:
  method: lhs
  samples: 512
  seed: 20260613
  noise_seeds: [plant.seed]
  parameters:
    plant.J_A: {kind: uniform, relative: 0.2}
    plant.b_f: {kind: uniform, relative: 0.2}
    plant.K_s: {kind: uniform, relative: 0.2}
    plant.K_pv: {kind: uniform, relative: 0.2}
    plant.K_iv: {kind: uniform, relative: 0.2}
  spec:
    # the issue's example limit: tracking RMS below 0.01 N.m
    - {metric: tracking.rms_error, max: 0.01}
    # the command at its limit at most 1 % of the time (a loop that lives in saturation
    # no longer behaves as designed)
    - {metric: saturation.fraction, max: 0.01}
