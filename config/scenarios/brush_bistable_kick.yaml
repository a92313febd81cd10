name: brush_bistable_kick
description: >
  Brush tyre with partial sliding (brush paper, Table 1 parameter set beregi_table1) at l = 0.02 m,
  towed through a speed range where straight rolling is linearly stable but a large shimmy cycle
  coexists (bistable range below the subcritical boundary V_cr = 0.1556 m/s, the paper's Fig 7).
  A small kick decays; a large kick ends in persistent shimmy while the damper is off; a passive
  yaw damper engaged at 12 s suppresses it.
duration: 20.0                # s
model: brush_sliding
parameter_set: beregi_table1
overrides:
  caster_length: 0.02         # m
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 0.13]
  - [20.0, 0.15]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 0.2]                # small: decays (stable straight rolling)
  - [4.0, 2.0]                # large: jumps onto the shimmy cycle
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
  - [12.0, {mode: passive, passive_damping: 1.0}]   # N m s/rad
