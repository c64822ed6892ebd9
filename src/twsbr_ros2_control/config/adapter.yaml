# Parameters of twsbr_ros2_control_adapter (ros2 run twsbr_ros2_control adapter_node --ros-args
# --params-file <this file>). Generated from the tunables table (twsbr_core/tunables.py) by
# `python -m twsbr_bringup.parameters --readme README.md --configs src`; a test keeps it in sync.
# Commented out: unset, shown with the value it then takes.
/**:
  ros__parameters:
    wheel_joints: [left_wheel_joint, right_wheel_joint] # 2 values
    wheel_axis_signs: [1.0, 1.0]             # [-1, 1], 2 values
    # command_joints: [left_wheel_joint, right_wheel_joint] # 2 values; unset: the value of wheel_joints
    effort_controller: effort_controller
    joint_states_topic: /joint_states
    imu_topic: imu
    # robot:
      # R: 0.106                             # [m] (0, 100]; unset: the default
      # D: 0.438                             # [m] (0, 100]; unset: the default
    x_initial: 0.0                           # [m] [-1000000, 1000000]
    delta_initial: 0.0                       # [rad] [-1000000, 1000000]
    zero_at_start: true
    pitch_offset: 0.0                        # [rad] [-1.5, 1.5]
    # pairing:                               # exact | latest; unset: exact with use_sim_time, latest otherwise
    max_imu_age: 0.05                        # [s] [0, 10]
    hold_timeout: 0.2                        # [s] [0, 3600]
    # actuator:
      # torque_limit: 100.0                  # [N m] (0, 10000]; unset: the value of control.torque_limit
    sensor_qos: reliable                     # reliable | best_effort
    diagnostics_period: 1.0                  # [s] [0, 3600]
