# Defaults of twsbr_controller (controller_node). Overrides: 0 / '' / unset = scenario.
/**:
  ros__parameters:
    scenario: paper_scenario_1
    law: ''                      # coupled | paper
    model: ''                    # physical | paper
    k: 0.0                       # reaching gain
    epsilon: 0.0                 # boundary layer
    beta: 0.0                    # linear reaching gain [1/s]
    lambda: 0.0                  # sliding variable (19) [1/s]
    # sliding_poles: [-6.0, -7.0, -8.0]   # coupled law poles [1/s]; unset = scenario
    torque_limit: 0.0            # per-wheel limit [N m]
    wheel_joints: [left_wheel_joint, right_wheel_joint]
    estimate_timeout: 0.5        # latch fault + zero torque: samples this far apart [s] (sample time; wall too in realtime)
    fall_pitch: 1.0              # latch fault + zero torque when |psi-hat| exceeds this [rad]
    diagnostics_period: 1.0      # /diagnostics period [s, wall]; 0 = off
    clock_from_stamps: true      # use_sim_time: node clock from sample stamps, no /clock sub
