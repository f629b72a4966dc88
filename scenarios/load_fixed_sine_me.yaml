name: load_fixed_sine_me
description: >
  Paper Fig. 9 (Zou et al., Section IV-B, first experiment) with the plant as FMI 2.0
  Model Exchange (SeaPlantME, integrated by the master with CVODE at rtol 1e-10, the
  controller's command held over each 1 ms step as the co-simulation plant holds it):
  the load is fixed, the torque reference is a 0.033 N.m sine at 2 Hz, the H2 2-DOF
  controller is compared with the PI controller 204 + 111/s. The sensor noise is OFF
  here (noise_variance 0): the ME plant draws its seeded noise at its own time events,
  a different sequence from the co-simulation plant's, so only a noise-free run can be
  compared sample by sample with load_fixed_sine on the SeaPlant (tests/cosim/test_me_scenarios.py:
  max |tau_L difference| <= 1e-6 N.m).

time: {start: 0.0, stop: 5.0, step: 0.001}

instances:            # the controller is declared first: it runs first in each step
  controller:
    fmu: SeaController
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlantME
    # noise off: the ME noise generator is another sequence (see the description)
    parameters: {load_mode: 0, noise_variance: 0.0}
    solver: {method: cvode, rtol: 1.0e-10}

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
  # what is left on the true torque once the 2 Hz response is removed (no sensor noise)
  - {kind: noise, name: torque_noise, signal: plant.tau_L, frequency: 2.0, after: 1.0}
