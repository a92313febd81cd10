name: brush_bistable_kick
description: >
  Brush tyre with partial sliding (brush paper, Table 1 parameter set beregi_table1) at l = 0.02 m,
  towed at 0.13 m/s, where straight rolling is linearly stable but a large shimmy cycle coexists
  (bistable, below the subcritical boundary V_cr = 0.1556 m/s, the paper's Fig 7; the shipped risk map:
  a kick above about 0.22 rad/s starts a 0.2 rad cycle). The damper runs in auto from the start, its
  WARN-level law the map's damping for linear stability only (zero at a bistable point: the linear
  schedule leaves it unprotected). The monitor says WARN (bistable) before any kick; a small kick
  (0.2 rad/s) decays; a large kick (2 rad/s) starts shimmy, the monitor says ERROR and the damper's
  active law (gains placing the closed loop's rightmost root at -2 1/s) suppresses it, then steps
  back to the scheduled law; from 14 s the speed ramps towards V_cr and the monitor warns of the map
  margin (within 0.01 m/s of the boundary) before any oscillation grows; from 0.150 m/s, in the map's
  cell that holds V_cr, the map answers for its shimmy corner: ERROR and the damper active, pre-emptively.
duration: 24.0                # s
model: brush_sliding
parameter_set: beregi_table1
overrides:
  caster_length: 0.02         # m
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 0.13]
  - [14.0, 0.13]
  - [24.0, 0.152]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 0.2]                # small: decays (below the map's kick threshold)
  - [4.0, 2.0]                # large: jumps onto the shimmy cycle
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: auto, schedule_source: map, map_field: required_damping_linear, safety_factor: 1.5,
           gains_file: brush_sliding_beregi_table1_l0.02_gains.yaml}]
monitor:                      # monitor_node parameters
  rules.speed_margin_m_s: 0.01   # m/s: the brush's speeds are tenths of a m/s
