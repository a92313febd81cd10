name: creep_tyre_decaying_kick
description: >
  Caster on a creep-force tyre with relaxation length (review sec. 3, Fig. 3; parameter set
  creep_brush_table1, values from the brush paper's Table 1) at l = 0.085 m, just above the
  critical caster length l_cr = a + sigma = 0.08 m, towed at 1.0 rising to 1.5 m/s. Straight rolling
  is linearly stable (rightmost root about -0.6 +- 19.8j 1/s) and the model has no shimmy cycle
  there (the creep_tyre map: stable; below l_cr a kick grows without settling), so both kicks
  die out at about 3.1 Hz within a few seconds.
duration: 20.0                # s
model: creep_tyre
parameter_set: creep_brush_table1
overrides:
  caster_length: 0.085        # m
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s]
  - [0.0, 1.0]
  - [20.0, 1.5]
impulses:                     # [t s, caster-rate kick rad/s]
  - [1.0, 1.0]
  - [10.0, 2.0]
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
