# Parameters of twsbr_reference (ros2 run twsbr_reference reference_node --ros-args
# --params-file <this file>). Generated from the tunables table (twsbr_core/tunables.py) by
# `python -m twsbr_bringup.parameters --readme README.md --configs src`; a test keeps it in sync.
# Commented out: unset, shown with the value it then takes (from the default scenario).
/**:
  ros__parameters:
    scenario: paper_scenario_1
    # control:
      # model: physical                      # paper | physical; unset: the scenario's value
      # psi_reference: exact                 # exact | paper; unset: the scenario's value
    # reference:
      # alpha_limit: 0.6                     # [rad] (0, 1.5708]; unset: the scenario's value
    diagnostics_period: 1.0                  # [s] [0, 3600]
    clock_from_stamps: true
