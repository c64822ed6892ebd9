# Parameters of twsbr_observer (ros2 run twsbr_observer observer_node --ros-args
# --params-file <this file>). Generated from the tunables table (twsbr_core/tunables.py) by
# `python -m twsbr_bringup.parameters --readme README.md --configs src`; a test keeps it in sync.
# Commented out: unset, shown with the value it then takes (from the default scenario).
/**:
  ros__parameters:
    scenario: paper_scenario_1
    # rate: 200.0                            # [Hz] [1, 10000]; unset: the scenario's value
    # control:
      # model: physical                      # paper | physical; unset: the scenario's value
      # law: coupled                         # coupled | paper | lqr; unset: the scenario's value
    # observer:
      # theta: 10.0                          # [1/s] (0, 1000]; unset: the scenario's value
      # p0: 1.0                              # (0, 100]; unset: the scenario's value
      # output_gain: 1.0                     # (0, 1000]; unset: the scenario's value
      # max_substep: 0.001                   # [s] [1e-06, 0.1]; unset: the scenario's value
      # initial_estimate: [0.1, 0.24, 0.5, 0.5, 0.5, 0.0] # [m, rad, rad, m/s, rad/s, rad/s] [-1000, 1000], 6 values; unset: the scenario's value
      # initial_alpha: 0.0                   # [rad] [-1.5, 1.5]; unset: the scenario's value
      # start_at_measurement: false          # unset: the scenario's value
    command_wait_timeout: 5.0                # [s] [0, 3600]
    diagnostics_period: 1.0                  # [s] [0, 3600]
    clock_from_stamps: true
