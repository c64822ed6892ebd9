# Defaults of twsbr_sim (sim_node). Overrides: 0 / '' / < 0 (noise_power, seed) = scenario.
/**:
  ros__parameters:
    scenario: paper_scenario_1   # shipped name or YAML path
    mode: lockstep               # lockstep | realtime
    rate_hz: 0.0                 # control/sample rate [Hz]
    plant_model: ''              # physical | paper
    plant_step: 0.0              # plant RK4 step [s]
    noise_power: -1.0            # measurement noise power [SI^2 s]; 0 = no noise
    seed: -1                     # noise RNG seed
    duration: 0.0                # run length [s]
    exit_at_end: true
    command_timeout: 1.0         # lockstep: republish a sample after this long [s, wall]
    torque_limit: 0.0            # per-wheel actuator limit [N m], commands over it clamped (0 = scenario)
    hold_timeout: 0.2            # realtime: zero torque after this long without a valid command [s, wall]
    diagnostics_period: 1.0      # /diagnostics period [s, wall]; 0 = off
    wait_for_graph: true         # wait for observer/reference/controller (real time: and their answer to sample 0) before step 0
    wait_for_monitor: false      # also wait for a recorder (twsbr-launch sets true)
    wheel_joints: [left_wheel_joint, right_wheel_joint]  # realtime command order
