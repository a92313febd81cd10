# recorder_node's parameters at their defaults (SI units), in the ROS 2 params-file form:
#   ros2 run shimmy_ros recorder_node --ros-args --params-file config/params/recorder.yaml
/**/shimmy_recorder:
  ros__parameters:
    use_sim_time: false
    autostart: true                  # configure and activate at start; false: wait for a lifecycle manager
    output_dir: ""                     # bag directory to create; "" = rosbag2_<date-time> here
    topics:                            # relative names resolve in the node's namespace
      - caster/state
      - caster/tyre_wrench
      - damper/torque_command
      - towing/velocity
      - caster/kick
      - monitor/estimate
      - /diagnostics
      - /clock
    compression: zstd                  # zstd | lz4 | none
    chunk_size: 786432                 # bytes, uncompressed chunk size
    flush_period: 1.0                  # s, open chunk written this often (what a SIGKILL can lose); 0 = never
    discovery_period: 0.5              # s, how often the graph is searched for configured topics
    queue_depth: 1000                  # messages, history of each subscription
    run_config: ""                     # JSON object stored as the bag's run configuration
    topic_wait_timeout: 5.0            # s, configured topics not seen after this long are reported
