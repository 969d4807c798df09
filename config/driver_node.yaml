# driver_node: one per robot, started in namespace /observer or /target (issue 4).
# The key /**/driver_node matches both namespaced instances.
/**/driver_node:
  ros__parameters:
    use_sim_time: true
    robot: ''                    # '' = the namespace (observer | target)
    scenario: default            # gives the default limits of that robot
    max_speed_mps: 0.0           # <= 0: the scenario robot's max_speed
    max_accel_mps2: 0.0          # <= 0: the scenario robot's max_accel
    max_steer_rate_radps: 0.0    # <= 0: the scenario robot's max_turn_rate
    cmd_timeout_s: 0.5           # watchdog: ramp to a stop without cmd_vel
    control_period_s: 0.05
