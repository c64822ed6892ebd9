# Defaults of twsbr_mujoco (mujoco_plant_node). 0 / '' / [] / .nan = from the scenario.
/**:
  ros__parameters:
    scenario: paper_scenario_1   # shipped name or YAML path (slope, initial state, rate, duration)
    mode: lockstep               # lockstep | realtime
    rate_hz: 0.0                 # sample rate [Hz]
    timestep: 0.0                # MuJoCo step [s] (scenario plant.step: 0.5 ms)
    duration: 0.0                # run length [s]
    initial_lean: .nan           # psi(0) [rad] from the gravity vertical
    initial_state: []            # [x, psi, delta, x', psi', delta']
    slope_changes: []            # [time, value, duration, ...] [s, rad, s]
    exit_at_end: true
    command_timeout: 1.0         # lockstep: republish sample 0 / warn after this long [s, wall]
    wait_for_graph: true         # wait for adapter + observer/reference/controller (real time: and their answer to sample 0)
    wait_for_monitor: false      # also wait for a recorder's recorder_ready
    wheel_joints: [left_wheel_joint, right_wheel_joint]   # /joint_states order
    wheel_axis_signs: [1.0, 1.0] # hinge axis along body +y (+1) or -y (-1)
    command_joints: ['']         # order of /<effort_controller>/commands data ('' = wheel_joints)
    effort_controller: effort_controller
    effort_limit: 0.0            # motor limit per wheel [N m] (0 = none)
    friction: 2.0                # wheel/ground sliding friction coefficient
    joint_states_topic: /joint_states
    imu_topic: imu
    imu_frame_id: imu_link
