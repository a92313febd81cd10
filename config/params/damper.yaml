# damper_node's parameters at their defaults (SI units), in the ROS 2 params-file form:
#   ros2 run shimmy_ros damper_node --ros-args --params-file config/params/damper.yaml
/**/shimmy_damper:
  ros__parameters:
    use_sim_time: false
    autostart: true                  # configure and activate at start; false: wait for a lifecycle manager
    mode: "off"                        # off | passive | scheduled | active | auto (quoted: YAML's off is false)
    passive_damping: 0.0               # N m s/rad, passive: T = -c psi'
    angle_gain: 0.0                    # N m/rad, active: k_p
    rate_gain: 0.0                     # N m s/rad, active: k_d
    torque_limit: 10.0                 # N m, saturation
    torque_rate_limit: 1000.0          # N m/s, slew limit
    watchdog_timeout: 0.1              # s, an older state makes the command ramp to 0
    auto_floor_damping: 0.0            # N m s/rad, auto: the law where the monitor says OK
    auto_release_amplitude: 0.002      # rad, auto: active released below this amplitude ...
    auto_release_hold: 2.0             # s, ... held this long
    auto_monitor_timeout: 0.5          # s, auto: no estimate this long -> scheduled
    auto_fallback_damping: 0.0         # N m s/rad, scheduled law when the schedule cannot answer
    schedule_source: table             # table (schedule_file) | map (the sim's risk map)
    schedule_file: ""                  # YAML from `shimmy schedule`, relative to config/damping/
    map_field: required_damping        # required_damping | required_damping_linear
    safety_factor: 1.5                 # 1, map: factor on the map's damping
    gains_file: ""                     # active gains over speed, relative to config/damping/
    model: ""                          # map: model; "" = the sim's (asked from sim_node)
    parameter_set: ""                  # map: its parameter set
    # With model given (no sim): the model's parameters as its operating point, as in vehicle_nose_gear.yaml:
    # params:
    #   caster_length: 0.05            # m (`shimmy models` lists every model's, with units and ranges)
    sim_node: shimmy_sim               # node whose model and params.* are followed
    towing_speed: 1.0                  # m/s, schedule speed until towing/velocity arrives
    # On a vehicle (see vehicle_nose_gear.yaml):
    joint_name: caster                 # JointState joint of the caster
    state_qos: reliable                # caster/state subscription: reliable | sensor_data (best effort)
    speed_msg_type: TwistStamped       # type on towing/velocity: TwistStamped | Twist | Odometry
    stamp_source: header               # caster/state stamps (a rate differenced from positions): header | receive
