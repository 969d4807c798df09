# driver_node: one per robot, started in namespace /observer or /target.
# The key /**/driver_node matches both namespaced instances.
/**/driver_node:
  ros__parameters:
    use_sim_time: true           # follows the simulator's /clock
    robot: ''                    # '' = the namespace (observer | target)
    scenario: default            # gives the default limits of that robot
    max_speed_mps: 0.0           # <= 0: the scenario robot's max_speed
    max_accel_mps2: 0.0          # <= 0: the scenario robot's max_accel
    max_steer_rate_radps: 0.0    # <= 0: the scenario robot's max_turn_rate
    # Command arbitration (twist_mux style): the driver follows the source of highest
    # priority whose latest Twist is at most timeout_s old (s, node clock; <= 0 means
    # cmd_timeout_s). Topics are relative: in /observer, teleop/cmd_vel is
    # /observer/teleop/cmd_vel. A person's teleop overrides calibration_node's start-up
    # spin, which overrides the controller (controller_node; target_node in /target, where
    # nothing publishes calibration/cmd_vel and teleop/cmd_vel takes the target over);
    # when a source falls silent the next one alive takes over, ramped at max_accel.
    # The active source is on /diagnostics ('<node>: command source') and the latched
    # active_source (std_msgs/String, '' = none).
    sources: [teleop, calibration, controller]
    source:
      teleop: {topic: teleop/cmd_vel, priority: 30, timeout_s: 0.5}
      calibration: {topic: calibration/cmd_vel, priority: 20, timeout_s: 0.5}
      controller: {topic: cmd_vel, priority: 10, timeout_s: 0.0}
    # Locks (twist_mux style): a std_msgs/Bool topic (latched) that, while True, blocks
    # every source of lower priority; with nothing alive above it the watchdog brake
    # applies at once. timeout_s > 0 is a heartbeat (silent longer or never heard =
    # engaged); 0 = none. controller_stop is controller_node's: it engages it when its
    # planner or localizer has died (liveliness lost), so the robot stops at
    # watchdog_decel_mps2 instead of its 0.8 m/s^2 ramp. ([''] = no lock.)
    locks: [controller_stop]
    lock:
      controller_stop: {topic: controller/stop, priority: 15, timeout_s: 0.0}
    # Watchdog: with every source silent (or blocked by a lock), brake to a stop at watchdog_decel_mps2 (may
    # exceed max_accel; the World brakes at up to 4 m/s^2). cmd_timeout_s is the
    # controller's timeout (and the turret command's): 0.2 s = two periods of the 10 Hz
    # controller; with 4 m/s^2 a robot at 0.6 m/s stops 0.2 + 0.6 / 4 = 0.35 s
    # (+ <= 1 control period) after its last command (the requirement: <= 0.5 s; a
    # 0.5 s timeout alone would use up that budget).
    cmd_timeout_s: 0.2
    watchdog_decel_mps2: 4.0
    control_period_s: 0.05
    max_turret_rate_radps: 3.0    # clip of drive/turret/cmd_vel (cone sensors only)
    diagnostics_period_s: 1.0     # the command-source status; also at once on a change
