# Gap-to-optimal suite: the default suite as of 17:50 UTC (40 s
# trials, six on-line strategies) cut to its first 8 scenarios (default, pillars, rooms,
# the first 5 random maps; same seeds), so the joint-state DP of every map stays
# affordable.  Run it once as is and once with
# --strategies optimal_worst_case,optimal_expected; bench.optimal_gap pairs the trials.
name: optimal_ceiling
duration_s: 40
control_period_s: 0.1
trials: 1
seed: 0
target_speed_mps: null
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive, waypoints]
strategies:
  - chase
  - max_probability
  - max_probability_heading
  - max_escape_time
  - max_escape_time_geodesic
  - escape_lookahead
scenarios:
  - default
  - scenarios/pillars.yaml
  - scenarios/rooms.yaml
  - {random_maps: {count: 5, seed: 1000}}
