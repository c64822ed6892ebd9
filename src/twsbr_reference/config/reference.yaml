# Defaults of twsbr_reference (reference_node). Overrides: 0 / '' = scenario.
/**:
  ros__parameters:
    scenario: paper_scenario_1
    model: ''                    # physical | paper
    psi_reference_mode: ''       # exact | paper (eq. 18)
    alpha_limit: 0.0             # |alpha-hat| clamp for psi_ref [rad]
    diagnostics_period: 1.0      # /diagnostics period [s, wall]; 0 = off
    clock_from_stamps: true      # use_sim_time: node clock from sample stamps, no /clock sub
