# Wheel groups of one graph (`graph --groups trolley_front_casters`): a shopping trolley's two front
# casters, the thesis' trolley wheel (takacs2005thesis ch. 4, eq (113), set takacs2005_trolley) at
# l = 0.05 m and 5 m/s, bistable there (rigid_caster_bistable_kick). The left wheel starts from a large
# angle, past the unstable cycle: it grows into shimmy; the right one from a small angle, which decays.
# Each group: namespace, model, parameter_set, params (the sim's params.*, SI), options, sim (other
# sim_node parameters, but real_time_factor and publish_clock: one timeline, the first group's /clock),
# damper and monitor (damper_node and monitor_node parameters).
groups:
  - namespace: front_left
    model: rigid_caster
    parameter_set: takacs2005_trolley
    params: {caster_length: 0.05, towing_speed: 5.0}   # m, m/s
    sim: {initial_caster_angle: 0.6}                     # rad: beyond the unstable cycle
    damper: {mode: "off"}
    monitor: {rules.speed_margin_m_s: 0.1}               # m/s
  - namespace: front_right
    model: rigid_caster
    parameter_set: takacs2005_trolley
    params: {caster_length: 0.05, towing_speed: 5.0}
    sim: {initial_caster_angle: 0.02}                    # rad: decays
    damper: {mode: "off"}
    monitor: {rules.speed_margin_m_s: 0.1}
