planner_node:
  ros__parameters:
    scenario: default
    strategy: escape_lookahead    # chase | max_probability[_heading|_cartesian] | max_escape_time[_geodesic] | escape_lookahead | offline | optimal_*
    n_headings: 16                # M candidate headings
    n_speeds: 4                   # S candidate speeds (M*S moves + stay = 65 actions)
    horizon_s: 0.0                # action duration; 0 = scenario stage_period
    target_speed_mps: 0.0         # ||v_t||; 0 = scenario target max_speed
    planning_period_s: 0.05       # least time between decisions; each new image's estimate triggers one (0 = stage_period)
    fallback_period_s: 0.0        # decide on a timer when estimates stop for this long (0 = stage_period)
    estimate_timeout_s: 1.0
    pose_timeout_s: 2.0
    frame_id: map
