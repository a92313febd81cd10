# monitor_node's parameters at their defaults (SI units), in the ROS 2 params-file form:
#   ros2 run shimmy_ros monitor_node --ros-args --params-file config/params/monitor.yaml
/**/shimmy_monitor:
  ros__parameters:
    use_sim_time: false
    autostart: true                  # configure and activate at start; false: wait for a lifecycle manager
    joint_name: caster                 # JointState joint to monitor
    state_qos: reliable                # caster/state subscription: reliable | sensor_data (best effort)
    speed_msg_type: TwistStamped       # type on towing/velocity: TwistStamped | Twist | Odometry
    model: ""                          # whose risk map; "" = the sim's (asked from sim_node)
    parameter_set: ""                  # its parameter set; with model "": the sim's
    map_file: ""                       # risk map (.nc); "" = config/maps/<model>_<set>.nc
    # With model given (no sim): the model's parameters as its operating point, as in vehicle_nose_gear.yaml:
    # params:
    #   caster_length: 0.05            # m (`shimmy models` lists every model's, with units and ranges)
    sim_node: shimmy_sim               # node whose model, set and params.* are followed
    estimate_rate: 20.0                # Hz, judging and monitor/estimate rate
    startup_wait: 3.0                  # s, after the first state, for the sim's answer and the speed
    input_timeout: 0.0                 # s, no caster state this long: STALE; 0 = max(3 / estimate_rate, 0.5 s)
    stamp_source: header               # caster/state stamps: header | receive (the node clock at reception)
    estimator:                         # shimmy_ros.estimation.EstimatorSettings
      sample_rate_hz: 1000.0           # Hz, the estimator's grid: set the state rate (the sim's publish_rate)
      band_low_hz: 0.2                 # Hz, band of interest ...
      band_high_hz: 30.0               # Hz, ... at most 0.4 sample_rate_hz
      window_periods: 3.0              # periods of the slowest mode in the fit window
      min_periods: 2.0                 # periods seen before an estimate is valid
      noise_floor: 0.0001              # rad, amplitudes below are never valid
      detection_snr_db: 20.0           # dB, least SNR of a valid mode
      max_damping_ratio: 0.3           # 1, more damped modes are transients
      points_per_period: 16.0          # samples per period of the fastest mode in the window
      rms_window_s: 2.0                # s, sliding RMS window
      refit_interval_s: 0.05           # s, between two refits
      max_gap_s: 0.05                  # s, a longer gap restarts the estimate
    rules:                             # shimmy_ros.estimation.RuleSettings (README: Monitor)
      shimmy_amplitude: 0.005          # rad, sustained above: ERROR
      shimmy_cycles: 6.0               # cycles above shimmy_amplitude for ERROR
      rms_limit: 0.0035355339059327372 # rad, band-limited RMS limit (a shimmy_amplitude sinusoid's RMS)
      growth_rate_limit_1_s: 0.05      # 1/s, least growth rate of a growing oscillation
      growth_significance: 3.0         # standard deviations of the growth estimate
      growth_cycles: 1.0               # consecutive cycles growing
      micro_cycles: 6.0                # cycles below shimmy_amplitude for the micro-shimmy WARN
      speed_margin_m_s: 0.5            # m/s, closer to a region boundary: WARN
      committed_margin: 1.25           # x the map's unstable cycle: a swing past it at a bistable point is ERROR
      clear_ratio: 0.8                 # 1, hysteresis of a raised rule
      hold_s: 3.0                      # s, a rule stays raised at least this long
