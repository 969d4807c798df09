# Goal-directed targets (intent inference): intent_dp against reach_guard.
#
# Cluttered indoor maps with five destinations each (tracker_planner/mapgen.py,
# `destinations: 5`): the destinations are part of the map and known to the observer;
# the target's route and current destination are not. The target runs 1.3x faster
# than the observer (target_speed_ratio), so it can only be kept in view by
# anticipating where it goes. Layouts: office corridors and rooms with doors, chosen
# by reach_guard's headroom on goal-directed targets on other seeds (9800-9803: about
# 76 % and 90 % visible); the open clutter layout was left out because reach_guard
# keeps a goal-directed target in view ~96 % of the time there (no room for a gain).
# The random and evasive rows check the fallback: with no credible destination
# intent_dp is reach_guard.
#
# 2 strategies x 3 behaviours x 16 maps x 1 seed = 96 trials of 60 s (ideal
# perception: about 5 CPU-minutes; camera: about 25).
name: intent
duration_s: 60
control_period_s: 0.1
trials: 1
seed: 0
target_speed_ratio: 1.3
behaviours: [goals, random, evasive]
strategies: [reach_guard, intent_dp]
scenarios:
  - {random_maps: {style: corridors, count: 8, seed: 6000, destinations: 5}}
  - {random_maps: {style: rooms, count: 8, seed: 6000, nx: 4, ny: 3, furniture: 1,
                   destinations: 5}}
