# Paper Figure 3a (Sec. 3.2): the geometry and target route of fig2, but the target only
# counts as visible when it is in sight AND between 10 and 25 units away (loss.distance_band),
# and the observer's speed varies in [0, 3] with a motion loss proportional to speed
# (distance moved).  Run with `--actions speeds`.  Visibility loss 500.
name: fig3a
workspace: [100.0, 100.0]
obstacles:
  - [[15, 70], [35, 70], [35, 82], [15, 82]]
  - [[45, 64], [58, 64], [58, 85], [45, 85]]
  - [[68, 70], [88, 70], [88, 80], [68, 80]]
  - [[12, 40], [28, 40], [28, 55], [12, 55]]
  - [[38, 38], [55, 38], [55, 52], [38, 52]]
  - [[65, 37], [80, 37], [80, 55], [65, 55]]
  - [[20, 10], [40, 10], [40, 26], [20, 26]]
  - [[52, 12], [62, 12], [62, 26], [52, 26]]
  - [[72, 8], [92, 8], [92, 22], [72, 22]]
observer: {start: null, radius: 0.0, max_speed: 3.0}
target:
  radius: 0.0
  max_speed: 3.0
  motion: {type: waypoints, speed: 3.0, points: [[5, 95], [95, 92], [95, 60], [8, 60],
                                                 [8, 31], [95, 31]]}
sensor: {min_range: 0.0, max_range: .inf}
stage_period: 1.0
stages: 105
loss: {visibility_penalty: 500, motion: proportional, distance_band: [10.0, 25.0]}
