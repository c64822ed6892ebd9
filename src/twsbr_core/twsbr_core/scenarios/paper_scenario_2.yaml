# Paper section 4, second scenario (figures 10-18).
name: paper_scenario_2
description: >
  Scenario 1 plus a 1 rad yaw change starting at t = 45 s, white measurement noise of power
  1e-9 and the second set of disturbances.
duration: 60.0
rate: 200.0                      # [Hz] sample rate of the loop
initial_state: [0.0, 0.5, 0.0, 0.0, 0.0, 0.0]
plant: {model: physical, step: 5.0e-4}
control:
  model: physical
  law: coupled
  k: 16.0
  epsilon: 0.1
  beta: 10.0
  lambda: 10.0
  sliding_poles: [-6.0, -7.0, -8.0]
  torque_limit: 100.0
  psi_reference: exact
observer:
  theta: 10.0
  p0: 1.0
  initial_estimate: [0.1, 0.24, 0.5, 0.5, 0.5, 0.0]
  initial_alpha: 0.0
reference:
  x: {initial: 0.0, moves: [{start: 5.0, distance: 4.0, max_speed: 0.2, max_acceleration: 0.1}]}
  delta: {initial: 0.0, moves: [{start: 45.0, distance: 1.0, max_speed: 0.5, max_acceleration: 0.5}]}
slope:
  initial: 0.0
  changes: [{time: 20.0, value: 0.1, duration: 1.0}]   # onset at 20 s, 1 s ramp
# d1 = -0.2 sin(3 t), d2 = -0.2 cos(2 t), d3 = -0.3 sin(5 t)
disturbance:
  - {channel: x, amplitude: -0.2, frequency: 3.0, phase: 0.0}
  - {channel: psi, amplitude: -0.2, frequency: 2.0, phase: 1.5707963267948966}
  - {channel: delta, amplitude: -0.3, frequency: 5.0, phase: 0.0}
noise: {power: 1.0e-9, seed: 2}
