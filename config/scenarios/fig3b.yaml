# Paper Figure 3b (Sec. 3.2): many visual obstructions, the target at 3.0 units/stage and an
# observer limited to 1.5 units/stage (half the target's speed), 105 stages, visibility loss
# 500 and motion loss 1 per moving stage (run with the default `--actions headings`).  The
# paper's optimal observer loses the target in two stages and hurries right to reacquire it.
name: fig3b
workspace: [100.0, 100.0]
obstacles:
  - [[10, 78], [18, 78], [18, 86], [10, 86]]
  - [[28, 80], [36, 80], [36, 88], [28, 88]]
  - [[46, 76], [52, 76], [52, 86], [46, 86]]
  - [[62, 80], [70, 80], [70, 87], [62, 87]]
  - [[78, 76], [86, 76], [86, 85], [78, 85]]
  - [[20, 66], [26, 66], [26, 72], [20, 72]]
  - [[38, 64], [44, 64], [44, 71], [38, 71]]
  - [[56, 66], [62, 66], [62, 72], [56, 72]]
  - [[72, 63], [79, 63], [79, 70], [72, 70]]
  - [[13, 47], [19, 47], [19, 52], [13, 52]]
  - [[30, 44], [37, 44], [37, 53], [30, 53]]
  - [[46, 47], [54, 47], [54, 54], [46, 54]]
  - [[64, 44], [71, 44], [71, 53], [64, 53]]
  - [[80, 46], [88, 46], [88, 54], [80, 54]]
  - [[22, 36], [28, 36], [28, 41], [22, 41]]
  - [[56, 36], [62, 36], [62, 41], [56, 41]]
  - [[10, 14], [22, 14], [22, 24], [10, 24]]
  - [[32, 12], [42, 12], [42, 22], [32, 22]]
  - [[52, 16], [60, 16], [60, 24], [52, 24]]
  - [[70, 10], [80, 10], [80, 22], [70, 22]]
  - [[86, 16], [94, 16], [94, 24], [86, 24]]
observer: {start: null, radius: 0.0, max_speed: 1.5}
target:
  radius: 0.0
  max_speed: 3.0
  motion: {type: waypoints, speed: 3.0, points: [[5, 95], [95, 92], [95, 60], [8, 60],
                                                 [8, 31], [95, 31]]}
sensor: {min_range: 0.0, max_range: .inf}
stage_period: 1.0
stages: 105
loss: {visibility_penalty: 500, motion: binary, distance_band: null}
