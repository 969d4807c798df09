# driver_node: one per robot, started in namespace /observer or /target.
# The key /**/driver_node matches both namespaced instances.
/**/driver_node:
  ros__parameters:
    robot: ''                    # '' = the namespace (observer | target)
    scenario: default            # gives the default limits of that robot
    max_speed_mps: 0.0           # <= 0: the scenario robot's max_speed
    max_accel_mps2: 0.0          # <= 0: the scenario robot's max_accel
    max_steer_rate_radps: 0.0    # <= 0: the scenario robot's max_turn_rate
    # Watchdog: without cmd_vel for cmd_timeout_s, brake to a stop at watchdog_decel_mps2
    # (may exceed max_accel; the World brakes at up to 4 m/s^2). 0.2 s = two periods of
    # the 10 Hz controller; with 4 m/s^2 a robot at 0.6 m/s stops 0.2 + 0.6 / 4 = 0.35 s
    # (+ <= 1 control period) after its last command, within the 0.5 s a stop may take
    # (a 0.5 s timeout alone would use all of it).
    cmd_timeout_s: 0.2
    watchdog_decel_mps2: 4.0
    control_period_s: 0.05
    max_turret_rate_radps: 3.0    # clip of drive/turret/cmd_vel (cone sensors only)
