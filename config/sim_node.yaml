# sim_node: the simulated world. It is the source of /clock and never uses sim time.
sim_node:
  ros__parameters:
    scenario: default            # path or name under config/scenarios/
    seed: 0
    real_time_factor: 1.0        # sim seconds per wall second
    tick_period_s: 0.01          # wall-clock stepping timer
    step_period_s: 0.01          # sim time per world step; publish times are multiples
    clock_period_s: 0.01         # /clock at 100 Hz sim time (0 = every step)
    odom_period_s: 0.02          # /observer/odom, /target/odom at 50 Hz
    ground_truth_period_s: 0.02  # /observer/ground_truth, /target/ground_truth at 50 Hz
    camera_period_s: 0.1         # image_raw + scan at 10 Hz
    cmd_timeout_s: 1.0           # stop a robot whose drive/cmd_vel went silent (sim s)
    start_paused: false          # run_trial starts paused, unpauses once the recorder listens
    start_match_timeout_s: 5.0
    image_width: 720
    image_height: 32
    pixel_noise_std: 2.0
    camera_yaw_offset_rad: 0.0   # calibration error for calibration_node to find
    frame_drop_rate: 0.0
    range_scale: 1.0             # scan range bias for calibration to find
    range_noise_std_m: 0.0
    shading_range_m: 15.0        # wall shading range when the sensor range is infinite
    odom_dist_noise_per_sqrt_m: 0.01
    odom_yaw_noise_per_sqrt_m: 0.01
    odom_dist_scale_error: 0.0
    odom_yaw_drift_radps: 0.0
    substep_s: 0.02              # longest physics substep
    default_max_accel_mps2: 1.0  # limits of a robot whose scenario gives none
    default_max_decel_mps2: 4.0  # every robot brakes at least this hard
    default_max_turn_rate_radps: 2.0
    solver_iterations: 10        # pymunk
    collision_slop_m: 0.001      # pymunk
