/**/controller_node:
  ros__parameters:
    scenario: default
    member: ""                # team member served (observers: name); "" = the first
    control_period_s: 0.1
    max_speed_mps: 0.0            # 0 = scenario observer limits
    max_accel_mps2: 0.0
    max_turn_rate_radps: 0.0
    stale_after_s: 1.5
    clearance_m: 0.02
    map: known                    # known: keep clear of the scenario's obstacles; scan: only of what /observer/camera/scan has shown (unknown is not free)
    heading_gain: 3.0
    goal_tolerance_m: 0.03        # a goal this close is reached
    arrive_s: 0.0                 # slow down to reach the goal in this time; 0 = scenario stage_period
    lookahead_s: 0.4              # keep-clear check of the straight move over this time
    reverse_hysteresis_rad: 0.2
    allow_reverse: true
    pose_timeout_s: 1.0
    frame_id: map
    # Cone sensors only (scenario sensor.fov < 2*pi): /observer/turret/cmd_vel aims the camera.
    turret_gain: 3.0              # rad/s per rad of bearing error
    max_turret_rate_radps: 3.0
    estimate_timeout_s: 1.0       # hold the turret when the estimate is older (s)
    # Input liveliness: /planner/goal and /observer/pose have a 0.2 s DDS liveliness lease
    # (LIVELY_COMMAND_QOS). When the planner or the localizer dies, this lock of the
    # observer's driver (driver_node lock controller_stop) is engaged: the driver brakes at
    # its watchdog deceleration at once. Released when the input is alive again.
    stop_lock_topic: /observer/controller/stop
    stop_lock_period_s: 1.0       # the lock's state between changes (s)
