# gui_node: the graphic interface as visualization_msgs/MarkerArray on /gui/markers.
gui_node:
  ros__parameters:
    scenario: default          # run_trial overrides this with the trial's scenario
    publish_period_s: 0.2
    stale_after_s: 2.0
