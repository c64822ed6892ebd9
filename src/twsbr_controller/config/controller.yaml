# Parameters of twsbr_controller (ros2 run twsbr_controller controller_node --ros-args
# --params-file <this file>). Generated from the tunables table (twsbr_core/tunables.py) by
# `python -m twsbr_bringup.parameters --readme README.md --configs src`; a test keeps it in sync.
# Commented out: unset, shown with the value it then takes (from the default scenario).
/**:
  ros__parameters:
    scenario: paper_scenario_1
    # control:
      # law: coupled                         # coupled | paper | lqr; unset: the scenario's value
      # model: physical                      # paper | physical; unset: the scenario's value
      # k: 16.0                              # [N m] (0, 10000]; unset: the scenario's value
      # epsilon: 0.1                         # (0, 100]; unset: the scenario's value
      # beta: 10.0                           # [1/s] (0, 10000]; unset: the scenario's value
      # lambda: 10.0                         # [1/s] (0, 10000]; unset: the scenario's value
      # sliding_poles: [-6.0, -7.0, -8.0]    # [1/s] [-10000, 0), 3 values; unset: the scenario's value
      # torque_limit: 100.0                  # [N m] (0, 10000]; unset: the scenario's value
    wheel_joints: [left_wheel_joint, right_wheel_joint] # 2 values
    estimate_timeout: 0.5                    # [s] [0, 3600]
    fall_pitch: 1.0                          # [rad] [0.01, 3.14159]
    diagnostics_period: 1.0                  # [s] [0, 3600]
    clock_from_stamps: true
