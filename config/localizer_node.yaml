# localizer_node: landmark EKF localizer (tracker_planner.perception.localizer).
/**/localizer_node:
  ros__parameters:
    scenario: default
    member: ""                # team member served (observers: name); "" = the first
    publish_period_s: 0.025   # 40 Hz: margin over the 20 Hz goal when the CPU is busy
    initial_x_m: .nan        # NaN: the scenario's observer start
    initial_y_m: .nan
    initial_yaw_rad: .nan
    initial_sigma_xy_m: 0.1
    initial_sigma_yaw_rad: 0.05
    image_width: 720
    max_future_s: 0.5
    image_height: 32
    camera_frame: observer/camera
    odom_frame: observer/odom
    max_image_age_s: 0.8
    bearing_sigma_rad: 0.006
    range_sigma_m: 0.05
    range_sigma_frac: 0.02
    use_range: true
    odom_trans_sigma_per_m: 0.05
    odom_trans_sigma_per_rad: 0.01
    odom_rot_sigma_per_rad: 0.05
    odom_rot_sigma_per_m: 0.03
    floor_sigma_per_s: 0.002
    gate_chi2: 13.8
    recover_after_frames: 3
    recover_sigma_xy_m: 0.2
    recover_sigma_yaw_rad: 0.05
    history_s: 1.0
    max_odom_step_m: 1.0        # a longer odometry step is a reset (new reference)
    camera_yaw_offset_rad: 0.0
    range_scale: 1.0
