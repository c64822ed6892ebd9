# Defaults of twsbr_observer (observer_node). Overrides: 0 / '' = scenario.
/**:
  ros__parameters:
    scenario: paper_scenario_1
    theta: 0.0                   # high gain theta [1/s]
    p0: 0.0                      # P(0)
    output_gain: 0.0             # K = output_gain * I3
    max_substep: 0.0             # longest RK4 substep [s]
    model: ''                    # physical | paper
    law: ''                      # coupled | paper: observer (7); lqr: linear observer
    command_wait_timeout: 5.0    # lockstep: wait for control_effort [s, wall]; 0 = never
    diagnostics_period: 1.0      # /diagnostics period [s, wall]; 0 = off
    clock_from_stamps: true      # use_sim_time: node clock from sample stamps, no /clock sub
