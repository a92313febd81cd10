# sim_node's parameters at their defaults (SI units), in the ROS 2 params-file form:
#   ros2 run shimmy_ros sim_node --ros-args --params-file config/params/sim.yaml
# `/**/` matches the node in any namespace; a later --params-file or -p overrides.
/**/shimmy_sim:
  ros__parameters:
    use_sim_time: false
    autostart: true                  # configure and activate at start; false: wait for a lifecycle manager
    model: rigid_caster                # shimmy models
    parameter_set: takacs2005_trolley  # config/models/<name>.yaml
    model_options: [""]                # NAME=VALUE variants, e.g. ["contact_law=linear_creep"]
    publish_rate: 500.0                # Hz, state rate
    time_step: 0.0                     # s, integration step; 0 = the model's default
    real_time_factor: 1.0              # 1, simulated/wall speed; 0 = as fast as possible
    publish_clock: true                # publish /clock (simulated time)
    qos_depth: 100                     # messages, history of the published topics (reliable)
    initial_caster_angle: 0.0          # rad, at start and on ~/reset
    torque_noise_std: 0.0              # N m, white yaw-torque noise per period
    noise_seed: 0                      # seed of that noise
    command_timeout: 0.5               # s, damper torque falls back to 0 without commands
    wrench_decimation: 5               # 1, tyre wrench every N-th state
    # On a vehicle (see vehicle_nose_gear.yaml):
    joint_name: caster                 # name of the caster joint in caster/state
    joint_prefix: ""                   # prepended to the model's other joints (e.g. kingpin_lateral)
    frame_id: ""                       # header.frame_id of caster/state
    wrench_frame_id: contact           # header.frame_id of caster/tyre_wrench
    state_qos: reliable                # reliable | sensor_data (best effort) for caster/state, tyre_wrench
    speed_msg_type: TwistStamped       # type on towing/velocity: TwistStamped | Twist | Odometry
    # Model parameters (SI) default to the parameter set's; give any of them here, e.g. for the trolley
    # (`shimmy models` lists every model's, with units and ranges):
    # params:
    #   caster_length: 0.05            # m
    #   towing_speed: 5.0              # m/s, until towing/velocity arrives
    #   lateral_stiffness: 100.0       # N/m
    #   lateral_damping: 0.0           # N s/m
    #   yaw_damping: 0.0               # N m s/rad
