# Paper-like (Fig. 5): a hall with a grid of square pillars, metres.
name: pillars
workspace: [12.0, 9.0]
obstacles:
  - [[2.5, 2.0], [3.3, 2.0], [3.3, 2.8], [2.5, 2.8]]
  - [[5.6, 2.0], [6.4, 2.0], [6.4, 2.8], [5.6, 2.8]]
  - [[8.7, 2.0], [9.5, 2.0], [9.5, 2.8], [8.7, 2.8]]
  - [[2.5, 6.2], [3.3, 6.2], [3.3, 7.0], [2.5, 7.0]]
  - [[5.6, 6.2], [6.4, 6.2], [6.4, 7.0], [5.6, 7.0]]
  - [[8.7, 6.2], [9.5, 6.2], [9.5, 7.0], [8.7, 7.0]]
  - [[4.0, 4.1], [4.8, 4.1], [4.8, 4.9], [4.0, 4.9]]
  - [[7.2, 4.1], [8.0, 4.1], [8.0, 4.9], [7.2, 4.9]]
observer: {start: [1.2, 4.5], radius: 0.25, max_speed: 0.5, max_accel: 1.0, max_turn_rate: 2.0}
target:
  start: [2.8, 4.5]
  radius: 0.25
  max_speed: 0.5
  max_accel: 1.0
  max_turn_rate: 2.0
  motion: {type: random, seed: 3}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 120
