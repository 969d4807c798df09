# Paper Figure 2 (Sec. 3.2): 100 x 100 units, target at its maximum speed of 3 units/stage
# along a known route that starts in the upper left, 105 stages.  The observer may stay or move
# at speed 3 in any heading (eq. (4)); motion loss 1 per moving stage, visibility loss 500;
# its initial position is chosen by the planner (start: null).  Blocks separate the three
# streets the target drives along, so no single standing position sees the whole route.
name: fig2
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
loss: {visibility_penalty: 500, motion: binary, distance_band: null}
