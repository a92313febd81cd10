# One castered nose gear on a vehicle: the caster is the joint `nose_caster` of the vehicle's
# /joint_states (best effort, as robot drivers publish it), the towing speed the vehicle's
# nav_msgs/Odometry on /odom. Topics cannot be remapped in a params file, so each node is started with
# the remaps too:
#   ros2 run shimmy_ros monitor_node --ros-args --params-file config/params/vehicle_nose_gear.yaml \
#       -r caster/state:=/joint_states -r towing/velocity:=/odom
#   ros2 run shimmy_ros damper_node --ros-args --params-file config/params/vehicle_nose_gear.yaml \
#       -r caster/state:=/joint_states -r towing/velocity:=/odom
# and, to stand in for the vehicle (the trolley's parameter set as the gear), the sim with the same file
# and remaps. Only the values differing from the defaults (config/params/<node>.yaml) are given.
# The gear's own parameters (`params:`, SI, `shimmy models` lists them) are the map's operating point
# for the monitor and the damper, which have no sim to ask: give each the gear's values (a -p after the
# file overrides one, e.g. -p params.caster_length:=0.03). A misspelt or out-of-range one is refused.
/**/shimmy_sim:
  ros__parameters:
    model: rigid_caster
    parameter_set: takacs2005_trolley
    publish_rate: 100.0                # Hz, a typical joint_states rate
    publish_clock: false               # the vehicle's clock is the time source
    joint_name: nose_caster
    joint_prefix: "nose_"              # the model's kingpin_lateral -> nose_kingpin_lateral
    frame_id: nose_gear
    wrench_frame_id: nose_contact
    state_qos: sensor_data             # best effort: only best-effort subscribers receive it
    speed_msg_type: Odometry           # twist.twist.linear.x [m/s]
    params:
      caster_length: 0.05              # m, the gear's (the set's value)
/**/shimmy_monitor:
  ros__parameters:
    joint_name: nose_caster
    state_qos: sensor_data             # matches a best-effort and a reliable joint_states alike
    speed_msg_type: Odometry
    model: rigid_caster                # the map's model and set: no sim on a vehicle to ask
    # stamp_source: receive          # a driver that leaves header.stamp 0: stamp at reception
    parameter_set: takacs2005_trolley
    params:
      caster_length: 0.05              # m, the gear's: the map's operating point
    estimator:
      sample_rate_hz: 100.0            # Hz, the joint_states rate
/**/shimmy_damper:
  ros__parameters:
    mode: auto                         # the monitor picks the law (README: damper mode auto)
    schedule_source: map               # WARN: the map's damping at the gear's operating point ...
    model: rigid_caster                # ... of this model and set (no sim to ask)
    parameter_set: takacs2005_trolley
    params:
      caster_length: 0.05              # m, the gear's, as the monitor's
    # ERROR: PD gains over speed for the trolley at l = 0.05 m (config/damping/README.md); a gear of
    # another caster length needs its own table (shimmy schedule ... --gains)
    gains_file: rigid_caster_takacs2005_trolley_l0.05_gains.yaml
    passive_damping: 0.05              # N m s/rad, the law of mode:=passive
    joint_name: nose_caster
    state_qos: sensor_data
    speed_msg_type: Odometry
