# recorder_node: rosbag2 v9 MCAP recording with the rosbags library.
recorder_node:
  ros__parameters:
    bag_path: bag              # run_trial overrides this with <out>/bag
    topics: ['']               # [''] = every topic as it appears
    exclude: ['/rosout', '/parameter_events']
    split_period_s: 0.25       # a complete MCAP file every 0.25 s (own thread): a kill loses < 1 s
    discovery_period_s: 0.25
    stamp_source: publish      # bag time = publisher's send time; receive | sim also possible
    scenario_file: ''           # scenario YAML stored in the bag metadata (run_trial sets it)
    strategy: ''                # strategy name stored in the bag metadata (run_trial sets it)
    trial_duration_s: 0.0       # trial duration stored in the bag metadata (run_trial sets it)
