planner_node:
  ros__parameters:
    scenario: default
    strategy: reach_guard         # reach_guard | chase | chase_near | max_probability[_heading|_cartesian] | max_escape_time[_geodesic] | escape_lookahead | visibility_chase | offline | optimal_*
                                  # or a plugin: an installed entry point name, or module:attr (docs/strategies.md)
    n_headings: 16                # M candidate headings
    n_speeds: 4                   # S candidate speeds (M*S moves + stay = 65 actions)
    horizon_s: 0.0                # action duration; 0 = scenario stage_period
    target_speed_mps: 0.0         # ||v_t||; 0 = scenario target max_speed
    planning_period_s: 0.05       # least time between decisions; each new image's estimate triggers one (0 = stage_period)
    fallback_period_s: 0.0        # decide on a timer when estimates stop for this long (0 = stage_period)
    estimate_timeout_s: 1.0
    pose_timeout_s: 2.0
    frame_id: map
    preload_kernels: true         # load numba + scipy at start-up ('ready' on /diagnostics); false: after the first goal (run_trial's restarts)
    # Strategy-specific parameters, <strategy>.<key> (a nested map in this file): declared for
    # the chosen strategy only, typed by the default (write 1.0 for a double), read at start-up.
    # Unset keys keep the strategy's defaults; an unknown key or a wrong type stops the node
    # with an error naming the parameter; sections of other strategies are ignored.
    # A module:attr plugin's section is its name with ':' written '.', e.g.
    # example_strategy_plugin: {StandoffStrategy: {standoff_m: 0.9}}
    # optimal_worst_case:
    #   policy_file: /tmp/opt_worst_case.npz   # from `solve_optimal default --out /tmp/opt`; '' = solve at start-up (~5 CPU-s)
    #   execution: snap                        # snap | interpolate
    #   resolution_m: 0.0                      # 0 = automatic (~768 nodes); unused with policy_file
    #   discount: 0.95
    # optimal_expected:
    #   policy_file: /tmp/opt_expected.npz
    # offline:
    #   plan_file: /tmp/fig2_plan.json         # from `plan_offline fig2 --json > /tmp/fig2_plan.json`
    #   start_time_s: 0.0                      # time of the plan's stage 1
    #   resolution_m: 0.25                     # used without plan_file: plan at start-up
    # chase:
    #   distance_m: 1.5
    # max_escape_time:
    #   distance: euclidean                    # euclidean | geodesic
    #   t_cap_s: 1000.0
