# Parameters of twsbr_mujoco_plant (ros2 run twsbr_mujoco mujoco_plant_node --ros-args
# --params-file <this file>). Generated from the tunables table (twsbr_core/tunables.py) by
# `python -m twsbr_bringup.parameters --readme README.md --configs src`; a test keeps it in sync.
# Commented out: unset, shown with the value it then takes (from the default scenario).
/**:
  ros__parameters:
    scenario: paper_scenario_1
    mode: lockstep                           # lockstep | realtime
    # rate: 200.0                            # [Hz] [1, 10000]; unset: the scenario's value
    # duration: 60.0                         # [s] (0, 3600]; unset: the scenario's value
    # plant:
      # step: 0.0005                         # [s] [1e-06, 0.01]; unset: the scenario's value
    # initial_state: [0.0, 0.5, 0.0, 0.0, 0.0, 0.0] # [m, rad, rad, m/s, rad/s, rad/s] [-1000, 1000], 6 values; unset: the scenario's value
    # actuator:
      # torque_limit: 100.0                  # [N m] (0, 10000]; unset: the value of control.torque_limit
    exit_at_end: true
    command_timeout: 1.0                     # [s] [0.01, 3600]
    wait_for_graph: true
    wait_for_monitor: false
    wheel_joints: [left_wheel_joint, right_wheel_joint] # 2 values
    wheel_axis_signs: [1.0, 1.0]             # [-1, 1], 2 values
    # command_joints: [left_wheel_joint, right_wheel_joint] # 2 values; unset: the value of wheel_joints
    effort_controller: effort_controller
    joint_states_topic: /joint_states
    imu_topic: imu
    imu_frame_id: imu_link
    friction: 2.0                            # (0, 1000]
