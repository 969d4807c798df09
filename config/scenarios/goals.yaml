# The default office with a goal-directed target: it walks between five known places
# (doors, desks) along shortest free paths; the observer knows the places, not the route.
# Units: metres, seconds, radians (REP 103). Landmark posts carry colour codes
# (tracker_planner.colours) in the order listed here.
name: goals
workspace: [12.0, 9.0]
obstacles:
  - [[2.5, 2.0], [4.5, 2.0], [4.5, 3.2], [2.5, 3.2]]
  - [[6.5, 1.0], [7.3, 1.0], [7.3, 4.0], [6.5, 4.0]]
  - [[8.8, 5.2], [10.6, 5.2], [10.6, 6.0], [8.8, 6.0]]
  - [[2.0, 5.8], [3.0, 5.8], [3.0, 7.6], [2.0, 7.6]]
  - [[5.0, 5.5], [6.2, 6.2], [5.6, 7.2], [4.4, 6.5]]
landmarks:
  - {id: 1, position: [0.3, 0.3]}
  - {id: 2, position: [6.0, 0.3]}
  - {id: 3, position: [11.7, 0.3]}
  - {id: 4, position: [11.7, 4.5]}
  - {id: 5, position: [11.7, 8.7]}
  - {id: 6, position: [6.0, 8.7]}
  - {id: 7, position: [0.3, 8.7]}
  - {id: 8, position: [0.3, 4.5]}
  - {id: 9, position: [5.5, 3.8]}
observer: {start: [1.5, 1.2], radius: 0.25, max_speed: 0.6, heading: 0.0,
           max_accel: 0.8, max_turn_rate: 1.6}
target:
  start: [3.5, 1.2]
  radius: 0.25
  max_speed: 0.4
  max_accel: 0.8
  max_turn_rate: 1.6
  motion: {type: goals, destinations: [[1.0, 8.0], [11.0, 8.0], [11.0, 1.0], [5.5, 4.6],
                                     [1.0, 4.5]],
           pause_s: 2.0, change_of_mind_p: 0.02, heading_noise: 0.2, seed: 7}
sensor: {min_range: 0.3, max_range: 6.0}
stage_period: 0.5
stages: 240
loss: {visibility_penalty: 1, motion: binary, distance_band: null}
