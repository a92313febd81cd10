name: delayed_tyre_decaying_kick
description: >
  Caster on the elastic (delayed) tyre of the thesis (ch. 3, parameter set takacs2005_tyre from
  sec. 3.2.4 and Table 2: l = 0.023 m, 2a = 0.119 m, relative tyre damping D = 0.02) towed at a
  constant 0.1 m/s, just below the treadmill's minimum speed 0.1389 m/s, where straight rolling is
  linearly unstable. At 0.1 m/s it is weakly stable (rightmost roots about -0.10 +- 12.3j,
  -0.52 +- 3.3j and -0.74 +- 9.1j 1/s) and the model, linear in the tyre deformation with no sliding,
  has no cycle: each kick rings down slowly at about 1.96 Hz once the other modes have died out.
duration: 20.0                # s
model: delayed_tyre
parameter_set: takacs2005_tyre
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 0.1]
  - [20.0, 0.1]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 0.5]
  - [10.0, 1.0]
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
