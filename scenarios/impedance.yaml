name: impedance
description: >
  Paper Figs. 8 (simulation) and 11 (experiment): impedance control with
  phi_Ld = 0 while the handle is moved sinusoidally at 2 Hz (prescribed load
  motion, load_mode 1) with 10 mm of handle travel, 1.3793 rad at the winch
  (r = 7.25 mm). The virtual stiffness I_d is 0.2, 0.6, 1.0 and 1.4 K_s
  (K_s = 0.0484 N.m/rad: 0.00968, 0.02904, 0.0484, 0.06776 N.m/rad), each with
  and without the torque compensator C_L = G2, and with the inverse compensator
  of sea_fmu.core.impedance (beyond the paper). The rendered stiffness is the
  least-squares slope of tau_L against phi_L, shown beside the target I_d and
  the linear theory Re Z(j 2 pi f) (sea_fmu.core.impedance).

time: {start: 0.0, stop: 3.0, step: 0.001}

instances:
  controller:
    fmu: SeaController
    parameters: {mode: 1, structure: 0, B_d: 0.0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    parameters: {load_mode: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  plant.phi_L_in: {kind: sine, amplitude: 1.3793, frequency: 2.0}
  controller.phi_L_ref: {kind: constant, value: 0.0}

record: [plant.phi_L, plant.tau_L, controller.tau_d, controller.omega_d, plant.omega_cmd,
         plant.phi_A]

variants:
  compensated: {controller.compensator: true, controller.compensator_kind: 0}
  # beyond the paper: C_L = (G2 + I_d (1 - G1))/G1 with a 100 Hz low-pass (sea_fmu.core.impedance)
  inverse: {controller.compensator: true, controller.compensator_kind: 1}
  uncompensated: {controller.compensator: false}

grid:
  - param: controller.I_d
    values: [0.00968, 0.02904, 0.0484, 0.06776]
    labels: [Id_0.2Ks, Id_0.6Ks, Id_1.0Ks, Id_1.4Ks]

metrics:
  - {kind: stiffness, name: stiffness, torque: plant.tau_L, angle: plant.phi_L,
     target: controller.I_d, theory: controller, after: 1.0}
  - {kind: tracking, name: torque_tracking, reference: controller.tau_d, output: plant.tau_L,
     command: controller.omega_d, after: 1.0}
