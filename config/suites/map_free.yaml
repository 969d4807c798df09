# Map-free tracking: the same strategies with the scenario's map (evaluate --map known)
# and with only what the observer's scan has shown (--map scan; tracker_planner.mapfree).
#
# Maps the project had never seen when this suite was written: fresh seeds (7100-7103)
# of the three generated indoor layouts of the default suite (corridors, clutter, rooms),
# fixed before any strategy ran on them; nothing was tuned on them.  Random and evasive
# targets at the observer's speed (target_speed_mps: null), two seeds per map and
# behaviour: 24 trials per strategy x behaviour x map mode.
#
# Run both modes:  evaluate --suite config/suites/map_free.yaml --map known --markdown
#                  evaluate --suite config/suites/map_free.yaml --map scan --markdown
name: map_free
duration_s: 30
control_period_s: 0.1
trials: 2
seed: 0
target_speed_mps: null
perception: {sigma_m: 0.0, miss_prob: 0.0}
behaviours: [random, evasive]
strategies:
  - reach_guard
  - escape_tree
  - chase
scenarios:
  - {random_maps: {style: corridors, count: 4, seed: 7100}}
  - {random_maps: {style: clutter, count: 4, seed: 7100, n_obstacles: 24, size_m: 1.6,
                   min_gap_m: 0.6}}
  - {random_maps: {style: rooms, count: 4, seed: 7100, nx: 4, ny: 3, furniture: 1}}
