# Paper section 4, first scenario (figures 2-9).
name: paper_scenario_1
description: >
  Balance from psi(0) = 0.5 rad, follow a trapezoidal-speed move of 4 m, with the friction
  disturbances of section 4 and a 0.1 rad uphill slope that appears at t = 20 s.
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
  delta: {initial: 0.0, moves: []}
slope:
  initial: 0.0
  changes: [{time: 20.0, value: 0.1, duration: 1.0}]   # onset at 20 s, 1 s ramp
# d1 = -0.3 sin(3 pi t), d2 = -0.02 sin(2 pi t + pi), d3 = -0.2 sin(5 pi t)
disturbance:
  - {channel: x, amplitude: -0.3, frequency: 9.42477796076938, phase: 0.0}
  - {channel: psi, amplitude: -0.02, frequency: 6.283185307179586, phase: 3.141592653589793}
  - {channel: delta, amplitude: -0.2, frequency: 15.707963267948966, phase: 0.0}
noise: {power: 0.0, seed: 1}
