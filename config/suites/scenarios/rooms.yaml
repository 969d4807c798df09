# Paper-like: two rooms joined by two doorways and an L-shaped corner, metres.
name: rooms
workspace: [12.0, 9.0]
obstacles:
  - [[5.8, 0.0], [6.2, 0.0], [6.2, 2.6], [5.8, 2.6]]
  - [[5.8, 3.8], [6.2, 3.8], [6.2, 5.6], [5.8, 5.6]]
  - [[5.8, 6.8], [6.2, 6.8], [6.2, 9.0], [5.8, 9.0]]
  - [[1.5, 5.5], [3.8, 5.5], [3.8, 5.9], [1.9, 5.9], [1.9, 7.5], [1.5, 7.5]]
  - [[8.5, 1.5], [10.5, 1.5], [10.5, 3.5], [8.5, 3.5]]
observer: {start: [2.5, 2.0], radius: 0.25, max_speed: 0.5, max_accel: 1.0, max_turn_rate: 2.0}
target:
  start: [4.0, 2.5]
  radius: 0.25
  max_speed: 0.5
  max_accel: 1.0
  max_turn_rate: 2.0
  motion: {type: random, seed: 4}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 120
