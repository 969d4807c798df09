# Ablation of reach_guard's look-ahead (docs/strategies.md): the default suite's maps,
# seeds and trials, random and evasive targets, reach_guard with w_vis: 0 (no look-ahead:
# chase_near's 0.8 m free-path following with the goal lead, the drivable-move filter and
# the ballistic search).  Compare with reach_guard's rows
# of the default table.
name: reach_guard_no_lookahead
duration_s: 30
control_period_s: 0.1
trials: 2
seed: 0
target_speed_mps: null
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive]
strategies: [reach_guard]
strategy_params: {reach_guard: {w_vis: 0.0}}
scenarios:
  - default
  - scenarios/pillars.yaml
  - scenarios/rooms.yaml
  - {random_maps: {style: corridors, count: 8, seed: 5000}}
  - {random_maps: {style: clutter, count: 8, seed: 5000, n_obstacles: 24, size_m: 1.6,
                   min_gap_m: 0.6}}
  - {random_maps: {style: rooms, count: 8, seed: 5000, nx: 4, ny: 3, furniture: 1}}
