name: impulse
description: >
  Paper Fig. 12: an instantaneous load motion. The handle is free (load_mode 2)
  and held by a relaxed human arm (HumanArm: an impedance around a held
  position); a 10 ms torque pulse of 0.05 N.m at t = 0.5 s knocks it, and the
  slider oscillates and decays under impedance control with the compensator.
  The decay of phi_L after the pulse gives the log decrement, the decay ratio
  per period and the damping ratio, for the paper's stiffness range
  I_d = 0.2 ... 1.4 K_s.

time: {start: 0.0, stop: 2.0, step: 0.001}

instances:
  controller:
    fmu: SeaController
    parameters: {mode: 1, structure: 0, compensator: true, Ts: 0.001}
  # the plant is declared before the arm, so in each step the plant integrates over
  # [t, t + h] with the arm's torque at t, then the arm reads the handle at t + h
  # (declared the other way round, the arm's output for t + h, pulse included,
  # would drive the plant one step early)
  plant:
    fmu: SeaPlant
    parameters: {load_mode: 2}
  human:
    fmu: HumanArm
    parameters: {amplitude: 0.0, frequency: 0.0, offset: 0.0, pulse_time: 0.5,
                 pulse_amplitude: 0.05, pulse_duration: 0.01}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}
  - {from: human.tau_h, to: plant.tau_h}
  - {from: plant.phi_L, to: human.phi_L}
  - {from: plant.omega_L, to: human.omega_L}

sources:
  controller.phi_L_ref: {kind: constant, value: 0.0}

record: [plant.phi_L, plant.omega_L, plant.tau_L, human.tau_h, controller.tau_d,
         controller.omega_d, plant.omega_cmd]

grid:
  - param: controller.I_d
    values: [0.00968, 0.0484, 0.06776]
    labels: [Id_0.2Ks, Id_1.0Ks, Id_1.4Ks]

metrics:
  - {kind: damping, name: decay, signal: plant.phi_L, after: 0.51}
