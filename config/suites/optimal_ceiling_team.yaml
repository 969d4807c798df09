# Gap-to-optimal suite for a team of two: the scenarios, seeds and trial length of
# optimal_ceiling.yaml (default, pillars, rooms, the first 5 random maps), with two
# observers (the second at a free start seeded by the trial), the target 1.5 x faster
# than each observer, and every team strategy plus one observer running reach_guard.
# Run it once as is and once with --strategies team_optimal; bench.optimal_gap pairs
# the trials (docs/optimal.md).
name: optimal_ceiling_team
duration_s: 40
control_period_s: 0.1
trials: 1
seed: 0
target_speed_ratio: 1.5
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive, waypoints]
observers: {default: 2, reach_guard: 1}
strategies:
  - reach_guard
  - team_independent
  - team_chase
  - team_cover
scenarios:
  - default
  - scenarios/pillars.yaml
  - scenarios/rooms.yaml
  - {random_maps: {count: 5, seed: 1000}}
