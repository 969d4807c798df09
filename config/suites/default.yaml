# Default strategy evaluation suite (since 2026-12-14 evening).
#
# Why these maps.  The first suite (now config/suites/open.yaml) was saturated on
# random targets: sparse convex obstacles, the Sec. 4.1 optimum at 100% and chase at
# 92.9% on its first 8 scenarios, so no strategy could gain 10 points there.  A suite
# has to leave headroom for the baseline, i.e. be cluttered enough that an
# equal-speed target regularly breaks line of sight.  Three generated indoor layouts
# (tracker_planner/mapgen.py), 8 maps each, were chosen by chase's headroom on random
# targets measured on *other* seeds (3000-3007, 30 s, 1 trial; not these seeds):
#   - corridors: 4 x 3 office blocks, 0.9-1.5 m corridors  (chase ~55% visible)
#   - clutter:   24 convex occluders of <= 1.6 m, 0.6 m gaps (chase ~80%)
#   - rooms:     4 x 3 rooms, one 0.9-1.2 m door per wall, furniture (chase ~92%)
# plus the paper-like scenarios (default office, pillars, two rooms).  The layouts
# were fixed before the strategies were compared on them; no layout was dropped for
# favouring a strategy.  Two seeds per scenario x behaviour (54 trials per strategy
# x behaviour) so that the 95% CIs are about +-5 points.
#
# The target's speed bound equals the observer's (target_speed_mps: null).  Trials
# of 30 s; 9 strategies x 3 behaviours x 27 scenarios x 2 seeds = 1458 trials,
# about 15 CPU-minutes (evaluate runs them on all cores).
name: default
duration_s: 30
control_period_s: 0.1
trials: 2
seed: 0
target_speed_mps: null
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive, waypoints]
strategies:
  - chase
  - chase_near
  - max_probability
  - max_probability_heading
  - max_escape_time
  - max_escape_time_geodesic
  - escape_lookahead
  - visibility_chase
  - reach_guard
scenarios:
  - default
  - scenarios/pillars.yaml
  - scenarios/rooms.yaml
  - {random_maps: {style: corridors, count: 8, seed: 5000}}
  - {random_maps: {style: clutter, count: 8, seed: 5000, n_obstacles: 24, size_m: 1.6,
                   min_gap_m: 0.6}}
  - {random_maps: {style: rooms, count: 8, seed: 5000, nx: 4, ny: 3, furniture: 1}}
