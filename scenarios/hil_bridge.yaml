name: hil_bridge
description: >
  Paper Fig. 9 (load fixed, 0.033 N.m sine at 2 Hz, feedback noise of variance
  0.01, 2-DOF against PI) through the hardware-in-the-loop bridge: the loop of
  load_fixed_sine.yaml with the plant swapped for SeaPlantBridge, which exchanges
  one UDP datagram per step with a rig (protocol v2, sea_fmu/hil/protocol.py).
  Start the rig first, with the plant of load_fixed_sine.yaml (its sensor noise
  and seed are the rig's, not the bridge's):
  "sea-fmu rig --port 50007 --fig9-noise --seed 1" (add --fast to answer as
  soon as computed instead of in real time). One rig serves both variants: each
  variant is one session, started from rest. On the virtual rig the records equal
  those of load_fixed_sine.yaml bit for bit. For a rig elsewhere, set host, and
  key_file to the file given to the rig's --key-file (a key is required off
  loopback). The pythonfmu bridge needs Python in the host; native: true will
  select the native bridge.

time: {start: 0.0, stop: 5.0, step: 0.001}

instances:            # the controller is declared first: it runs first in each step
  controller:
    fmu: SeaController
    parameters: {mode: 0, Ts: 0.001}
  plant:
    fmu: SeaPlantBridge
    parameters:
      host: 127.0.0.1   # the rig's address (loopback: no key needed)
      port: 50007       # sea-fmu rig --port (its default)
      key_file: ""      # the rig's --key-file (HMAC-SHA256 on every datagram); "": none
      timeout: 1.0      # wait for one step's reply [s]
      max_missed: 3     # steps in a row without a reply that stop the run (omega_d = 0)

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
  - {kind: noise, name: torque_noise, signal: plant.tau_L, frequency: 2.0, after: 1.0}
  - {kind: noise, name: command_noise, signal: controller.omega_d, frequency: 2.0, after: 1.0}
  - {kind: noise, name: sensor_noise, signal: plant.tau_L_meas, reference: plant.tau_L,
     after: 1.0}
