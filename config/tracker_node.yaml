# tracker_node: constant-velocity Kalman target tracker (tracker_planner.perception.target_tracker).
tracker_node:
  ros__parameters:
    scenario: default
    publish_period_s: 0.05     # predictions only after this long without an image
    image_width: 720
    image_height: 32
    camera_frame: observer/camera
    max_pose_age_s: 0.5
    max_future_s: 0.5
    target_radius_m: 0.0
    accel_sigma_mps2: 1.0
    bearing_sigma_rad: 0.006
    range_sigma_m: 0.04
    range_sigma_frac: 0.01
    width_range_sigma_frac: 0.1
    init_speed_sigma_mps: 0.5
    gate_chi2: 13.8
    reinit_after_rejects: 3
    reacquire_after_misses: 2
    camera_yaw_offset_rad: 0.0
    range_scale: 1.0
