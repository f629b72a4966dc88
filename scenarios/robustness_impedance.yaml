name: robustness_impedance
description: >
  Model mismatch on the paper's impedance task (Figs. 8 and 11, Zou et al.,
  Section IV-C) at a virtual stiffness I_d = 1.0 K_s (0.0484 N.m/rad) with the
  torque compensator C_L = G2: the handle is moved sinusoidally at 2 Hz (1.3793 rad
  at the winch, 10 mm of handle travel) and the rendered stiffness is the
  least-squares slope of tau_L against phi_L. The plant and the controller are
  separate instances, so this sweep perturbs the *plant's* J_A, b_f, K_s, K_pv and
  K_iv by +-20 % (Latin hypercube, 512 samples) while the controller keeps the
  nominal design of Table 1 (the model-mismatch study); the 2-DOF torque loop is
  compared with the PI baseline 204 + 111/s under the same impedance law. The
  rendered-stiffness error is stiffness.ratio - 1 (ratio = K / I_d). Run as a
  plain scenario it is the nominal sample; `sea-fmu sweep
  scenarios/robustness_impedance.yaml` runs the sweep.

time: {start: 0.0, stop: 3.0, step: 0.001}

instances:
  controller:
    fmu: SeaController
    native: true
    parameters: {mode: 1, B_d: 0.0, Ts: 0.001, I_d: 0.0484, compensator: true,
                 compensator_kind: 0}
  plant:
    fmu: SeaPlant
    native: true
    parameters: {load_mode: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  plant.phi_L_in: {kind: sine, amplitude: 1.3793, frequency: 2.0}
  controller.phi_L_ref: {kind: constant, value: 0.0}

record: [plant.phi_L, plant.tau_L, controller.tau_d, controller.omega_d, plant.omega_cmd]

variants:
  two_dof: {controller.structure: 0}
  pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}

metrics:
  - {kind: stiffness, name: stiffness, torque: plant.tau_L, angle: plant.phi_L,
     target: controller.I_d, after: 1.0}
  - {kind: tracking, name: torque_tracking, reference: controller.tau_d, output: plant.tau_L,
     command: controller.omega_d, after: 1.0}

sweep:
  method: lhs
  samples: 512
  seed: 20260614
  parameters:
    plant.J_A: {kind: uniform, relative: 0.2}
    plant.b_f: {kind: uniform, relative: 0.2}
    plant.K_s: {kind: uniform, relative: 0.2}
    plant.K_pv: {kind: uniform, relative: 0.2}
    plant.K_iv: {kind: uniform, relative: 0.2}
  spec:
    # rendered stiffness within 10 % of I_d
    - {metric: stiffness.ratio, min: 0.9, max: 1.1}
