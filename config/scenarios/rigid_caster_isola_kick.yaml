name: rigid_caster_isola_kick
description: >
  The shopping-trolley wheel (thesis takacs2005thesis, ch. 4, eq (113)) with lateral tyre damping
  k = 0.28 N s/m (parameter set takacs2005_trolley_isola), above the isola's birth at 0.2688 N s/m:
  at l = 0.06 m and 4 m/s straight rolling is linearly stable and no Hopf point is near, but an isola of
  1.2 rad cycles floats over it (thesis Figs 40-47; the shipped map: bistable, a kick above about
  68 rad/s starts shimmy). The damper runs in auto, its WARN-level law the map's damping for linear
  stability (zero: the linearisation is stable). The monitor says WARN (bistable) before any kick; a
  30 rad/s kick decays; a 120 rad/s hit starts the isola's shimmy, the monitor says ERROR and the
  active law (gains placing the linearised closed loop's rightmost root at -15 1/s with 20 ms of loop
  latency) suppresses it,
  then steps back; from 14 s the speed ramps towards 6.25 m/s, where the isola ends, and the monitor
  warns of the map's margin (within 0.5 m/s) before any oscillation grows.
duration: 24.0                # s
model: rigid_caster
parameter_set: takacs2005_trolley_isola
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 4.0]
  - [14.0, 4.0]
  - [24.0, 5.9]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 30.0]               # below the map's threshold: decays
  - [4.0, 120.0]              # above it: the isola's shimmy
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: auto, schedule_source: map, map_field: required_damping_linear, safety_factor: 1.5,
           gains_file: rigid_caster_takacs2005_trolley_isola_gains.yaml}]
