# Two different casters side by side in one graph (`graph --groups nose_gear_and_trolley`): an elastic
# tyre with partial sliding on a caster - the brush tyre model with the brush paper's set
# beregi_table1 at the main job's point (l = 0.02 m, 0.13 m/s: bistable), standing in for a nose gear
# (the package has no aircraft parameter set) - and a trolley wheel (set takacs2005_trolley) with a
# passive king-pin damper. Each monitor judges with its own model's shipped map.
groups:
  - namespace: nose_gear
    model: brush_sliding
    parameter_set: beregi_table1
    params: {caster_length: 0.02, towing_speed: 0.13}  # m, m/s
    sim: {initial_caster_angle: 0.01}                    # rad: inside the 0.033 rad unstable cycle
    damper: {mode: "off"}
  - namespace: trolley
    model: rigid_caster
    parameter_set: takacs2005_trolley
    params: {caster_length: 0.05, towing_speed: 5.0}   # m, m/s
    sim: {initial_caster_angle: 0.1}                     # rad
    damper: {mode: passive, passive_damping: 0.05}       # N m s/rad
