# calibration_node: start-up spin, least-squares camera yaw offset and range scale.
calibration_node:
  ros__parameters:
    scenario: default
    spin: true
    spin_rate_radps: 0.8
    spin_turns: 1.0
    collect_duration_s: 5.0
    output_path: calibration.yaml
    target_nodes: [tracker_node, localizer_node]
    apply_timeout_s: 30.0
    image_width: 720
    max_future_s: 0.5
    image_height: 32
    camera_frame: observer/camera
