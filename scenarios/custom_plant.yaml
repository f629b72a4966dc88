name: custom_plant
description: >
  The loop of load_fixed_sine.yaml (paper Fig. 9: 0.033 N.m at 2 Hz, feedback
  noise of variance 0.01, load fixed) with the plant given as an FMU *path*
  instead of a built-in name: the hardware-in-the-loop substitution pattern.
  Any FMI 2.0 co-simulation FMU with SeaPlant's inputs (omega_d, phi_L_in,
  tau_h) and outputs (tau_L, tau_L_meas, phi_A, omega_A, phi_L, omega_L,
  omega_cmd) can take the plant's place: your own plant model or a bridge to
  the rig. To swap it in, set instances.plant.fmu to its path, relative to this
  file (e.g. rig/SeaRigBridge.fmu) or absolute; ${VAR} expands an environment
  variable. Parameters the bridge does not have must be removed from
  instances.plant.parameters (sea-fmu validate lists them). As shipped, the path
  points at the built-in SeaPlant in the FMU cache ({builtin_dir}), loaded
  exactly as a user's FMU would be.

time: {start: 0.0, stop: 5.0, step: 0.001}

instances:
  controller:
    fmu: SeaController
    parameters: {mode: 0, structure: 0, Ts: 0.001}
  plant:
    fmu: "{builtin_dir}/SeaPlant.fmu"      # <- your plant FMU or rig bridge here
    parameters: {load_mode: 0, noise_variance: 0.01, seed: 1}

connections:
  - {from: controller.omega_d, to: plant.omega_d}
  - {from: plant.tau_L_meas, to: controller.tau_meas}
  - {from: plant.phi_L, to: controller.phi_L_meas}

sources:
  controller.tau_ref: {kind: sine, amplitude: 0.033, frequency: 2.0}

record: [controller.tau_ref, plant.tau_L, plant.tau_L_meas, controller.omega_d,
         plant.omega_cmd]

metrics:
  - {kind: tracking, name: tracking, reference: controller.tau_ref, output: plant.tau_L,
     command: controller.omega_d, after: 1.0}
  - {kind: noise, name: torque_noise, signal: plant.tau_L, frequency: 2.0, after: 1.0}
