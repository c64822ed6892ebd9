# Parameters of twsbr_sim (ros2 run twsbr_sim sim_node --ros-args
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
      # model: physical                      # paper | physical; unset: the scenario's value
      # step: 0.0005                         # [s] [1e-06, 0.01]; unset: the scenario's value
    # noise:
      # power: 0.0                           # [SI^2 s] [0, 1]; unset: the scenario's value
      # seed: 1                              # [0, 4294967295]; unset: the scenario's value
    # actuator:
      # torque_limit: 100.0                  # [N m] (0, 10000]; unset: the value of control.torque_limit
    exit_at_end: true
    command_timeout: 1.0                     # [s] [0.01, 3600]
    hold_timeout: 0.2                        # [s] [0, 3600]
    wait_for_graph: true
    wait_for_monitor: false
    wheel_joints: [left_wheel_joint, right_wheel_joint] # 2 values
    diagnostics_period: 1.0                  # [s] [0, 3600]
