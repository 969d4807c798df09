# target_node: drives the target by the scenario's target.motion.
target_node:
  ros__parameters:
    use_sim_time: true           # follows the simulator's /clock
    scenario: default
    seed: 0
    control_period_s: 0.1
    stale_after_s: 1.0
