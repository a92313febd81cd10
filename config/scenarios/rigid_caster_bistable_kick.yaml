name: rigid_caster_bistable_kick
description: >
  Shopping-trolley wheel on an elastic king pin (thesis ch. 4, eq (113) parameter set
  takacs2005_trolley) at the set's l = 0.05 m, just above the undamped critical length
  l_cr = 0.046 m of eq (87), towed at 5 m/s (the speed of Figs 29-31) slowing to 4.5 m/s. Straight
  rolling is linearly stable but the Hopf bifurcation is subcritical (the bistable situation of
  Figs 54-55): a small kick decays slowly, a large one grows into violent shimmy of about 1.5 rad at
  about 2.6 Hz (a near-square wave) that persists with the damper off.
duration: 20.0                # s
model: rigid_caster
parameter_set: takacs2005_trolley
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 5.0]
  - [20.0, 4.5]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 5.0]                # small: decays (stable straight rolling)
  - [4.0, 25.0]               # large: grows onto the violent shimmy cycle
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
