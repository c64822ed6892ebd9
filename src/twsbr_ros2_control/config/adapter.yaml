# Defaults of twsbr_ros2_control (adapter_node).
/**:
  ros__parameters:
    wheel_joints: [left_wheel_joint, right_wheel_joint]   # order of wheel_effort_commands data
    wheel_axis_signs: [1.0, 1.0] # per wheel_joints: +1 = joint axis along body +y (left)
    command_joints: ['']         # order of /<effort_controller>/commands data ('' = wheel_joints)
    effort_controller: effort_controller
    joint_states_topic: /joint_states
    imu_topic: imu
    wheel_radius: 0.106          # R [m]
    wheel_separation: 0.438      # D [m]
    x_initial: 0.0               # x [m] at the first sample
    delta_initial: 0.0           # delta [rad] at the first sample
    zero_at_start: true          # offsets from the first sample (encoders start anywhere)
    pitch_offset: 0.0            # added to the IMU pitch [rad]
    pairing: ''                  # exact | latest ('' = exact with use_sim_time, else latest)
    max_imu_age: 0.05            # latest pairing: max |stamp difference| [s]
    command_timeout: 0.5         # wall time: zero efforts after this long without commands [s]
    torque_limit: 100.0          # per-wheel limit [N m], commands over it clamped (0 = none)
    diagnostics_period: 1.0      # /diagnostics period [s, wall]; 0 = off
    sensor_qos: reliable         # reliable | best_effort
