# The open suite: the first default suite (until 2026-12-14 20:05 UTC), kept for
# comparison with its table in docs/strategies.md ("Open suite").  Sparse maps: on its
# first 8 scenarios the Sec. 4.1 optimum keeps a random target 100% visible and chase
# 92.9%, so it cannot show a 10-point gain on random targets (saturated).
# Default strategy evaluation suite: 20 seeded random cluttered maps
# (tracker_planner.mapgen) plus paper-like scenarios; the target's speed bound equals
# the observer's (target_speed_mps: null).  One 30 s trial per scenario x behaviour x
# strategy: 483 trials, about 4 CPU-minutes in all (2-3 minutes on 2 free cores).
name: open
duration_s: 30
control_period_s: 0.1
trials: 1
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
  - visibility_chase
scenarios:
  - default
  - scenarios/pillars.yaml
  - scenarios/rooms.yaml
  - {random_maps: {count: 20, seed: 1000}}
