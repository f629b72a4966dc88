name: load_fixed_sine
description: >
  Paper Fig. 9 (Zou et al., Section IV-B, first experiment): the load is fixed at
  the reference position and the torque reference is a 0.033 N.m sine at 2 Hz;
  white Gaussian noise of variance 0.01 (N.m^2) is added to the torque feedback
  (the plant's sensor noise, noise_variance, seeded). The H2 2-DOF controller
  (rho = 0.0005, lam = k = 1) is compared with the PI controller 204 + 111/s.
  Both track the reference; the PI command omega_d is far noisier (paper
  Fig. 9b/c).

time: {start: 0.0, stop: 5.0, step: 0.001}

instances:            # the controller is declared first: it runs first in each step
  controller:
    fmu: SeaController
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlant
    parameters: {load_mode: 0, noise_variance: 0.01, seed: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}

coupling: gauss-seidel

record: [controller.tau_ref, plant.tau_L, plant.tau_L_meas, controller.omega_d,
         plant.omega_cmd, plant.phi_A, plant.omega_A]

variants:
  two_dof: {controller.structure: 0}
  pi: {controller.structure: 1, controller.Kp: 204.0, controller.Ki: 111.0}

metrics:
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d, after: 1.0}
  # noise left on the true torque once the 2 Hz response is removed
  - {kind: noise, name: torque_noise, signal: plant.tau_L, frequency: 2.0, after: 1.0}
  # noise on the command (paper Fig. 9b/c)
  - {kind: noise, name: command_noise, signal: controller.omega_d, frequency: 2.0, after: 1.0}
  # the injected sensor noise itself (std 0.1 N.m for variance 0.01)
  - {kind: noise, name: sensor_noise, signal: plant.tau_L_meas, reference: plant.tau_L,
     after: 1.0}
