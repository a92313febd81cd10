name: treadmill_test
description: >
  A treadmill test as in beregi2019brush sect. 2: impulses of known size at several towing speeds,
  each response's decay observed, here to identify the wheel back with `shimmy identify`. The
  shopping-trolley caster (rigid_caster, set takacs2005_trolley) with a wheel whose parameters
  differ from the set's (caster length 0.06 m for 0.05 m, lateral damping 0.05 N s/m for 0), damper
  off, held at 3, 5 and 7 m/s with 0.1 s ramps between; three kicks of rising size (0.05, 0.1,
  0.2 rad/s) at each speed, 1.8 s apart. Straight rolling is linearly stable there (rightmost root
  -1.14 +- 43.8j 1/s at 3 m/s, -0.89 +- 43.4j at 7 m/s) and the kicks keep the angle below
  3 mrad, where the response is linear: each decays at 7 Hz, to 14-20 % by the next kick, which is
  twice as large. The last kick at 3 and 5 m/s rings on through the ramp to the next speed, so
  identify skips its response (the speed changed during it) and says so.
duration: 17.5                # s
model: rigid_caster
parameter_set: takacs2005_trolley
overrides:
  caster_length: 0.06         # m
  lateral_damping: 0.05       # N s/m
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]; two close points make a quick ramp
  - [0.0, 3.0]
  - [5.8, 3.0]
  - [5.9, 5.0]
  - [11.5, 5.0]
  - [11.6, 7.0]
impulses:                     # [t s, caster-rate kick rad/s]
  - [0.4, 0.05]
  - [2.2, 0.1]
  - [4.0, 0.2]
  - [6.2, 0.05]
  - [8.0, 0.1]
  - [9.8, 0.2]
  - [11.9, 0.05]
  - [13.7, 0.1]
  - [15.5, 0.2]
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
