# MuJoCo acceptance scenario (test/twsbr_mujoco/test_graph.py): balance from a 0.2 rad lean, a 1 m
# trapezoidal move, then a 5 degree (0.0873 rad) uphill slope appearing at t = 10 s over 1 s.
# The observer starts at the true initial state. No disturbance, no noise (the MuJoCo plant
# has neither: its differences from the model are its own physics).
name: mujoco_move_slope
description: >
  Balance from psi(0) = 0.2 rad, move 1 m from t = 3 s, hold on a 0.0873 rad (5 degree)
  uphill slope that ramps in over [10 s, 11 s].
duration: 20.0
rate: 200.0                      # [Hz] sample rate of the loop
initial_state: [0.0, 0.2, 0.0, 0.0, 0.0, 0.0]
plant: {model: physical, step: 5.0e-4}
control:
  model: physical
  law: coupled
  torque_limit: 100.0
  psi_reference: exact
observer:
  theta: 10.0
  p0: 1.0
  initial_estimate: [0.0, 0.2, 0.0, 0.0, 0.0, 0.0]
  initial_alpha: 0.0
reference:
  x: {initial: 0.0, moves: [{start: 3.0, distance: 1.0, max_speed: 0.3, max_acceleration: 0.3}]}
  delta: {initial: 0.0, moves: []}
slope:
  initial: 0.0
  changes: [{time: 10.0, value: 0.0873, duration: 1.0}]
noise: {power: 0.0, seed: 1}
