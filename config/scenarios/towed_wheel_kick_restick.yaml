name: towed_wheel_kick_restick
description: >
  Towed wheel with dry (Coulomb) friction and a rigid towing point (antali_towed, Sect. 6.2,
  parameter set towed_wheel_figs9_11: L = 0.4 m, N = 18.75 N, mu = 0.8, v = 10 m/s), started at
  the caster angle 0.096 rad of scenario 3 (above psi_P = 0.079 rad: it slips, then resticks) and
  slowed to 8 m/s. Rolling on a rigid towing point is first order in the caster angle, so this model
  has no shimmy: each kick sets the wheel slipping, it resticks and the angle returns to straight
  rolling without oscillating.
duration: 20.0                # s
model: towed_wheel
parameter_set: towed_wheel_figs9_11
initial_caster_angle: 0.096   # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 10.0]
  - [20.0, 8.0]
impulses:                     # [t s, caster-rate kick rad/s]
  - [4.0, 1.0]
  - [10.0, 5.0]
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
