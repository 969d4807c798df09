# Team suite (paper Sec. 5: several observers keep a faster target in view).
#
# The target's speed bound is 1.5 x each observer's (target_speed_ratio), so one
# observer cannot keep up through clutter.  One observer running reach_guard (the
# single-observer default) against two-observer teams: team_independent (each member
# runs reach_guard on its own: the baseline), team_chase and team_cover (one joint
# decision).  The maps are the default suite's three cluttered layouts with new seeds
# (6 each), fixed before any team strategy ran on them; the extra observer starts at a
# free spot seeded by the trial (evaluate --observers).  Random and evasive targets,
# 30 s trials: 4 strategies x 2 behaviours x 18 maps = 144 trials.
name: team
duration_s: 30
control_period_s: 0.1
trials: 1
seed: 0
target_speed_ratio: 1.5
observers: {default: 2, reach_guard: 1}
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive]
strategies:
  - reach_guard
  - team_independent
  - team_chase
  - team_cover
scenarios:
  - {random_maps: {style: corridors, count: 6, seed: 16000}}
  - {random_maps: {style: clutter, count: 6, seed: 16000, n_obstacles: 24, size_m: 1.6,
                   min_gap_m: 0.6}}
  - {random_maps: {style: rooms, count: 6, seed: 16000, nx: 4, ny: 3, furniture: 1}}
