provenance:
  model: brush_sliding
  method: safety_factor * max(required_damping - own yaw_damping, 0) from the risk
    map, speeds outside its speed axis clamped to its ends
  map_file: config/maps/brush_sliding_beregi_table1.nc
  map_sha256: 2717651a52b56ab00cc8f71f798d7f32fa6083bc2f87648409285f8115dfeb17
  map_parameter_hash: fbdb87036e19845cca0177c30290db27e71261dbcfefa1025193f67853e1f251
  map_created: '2026-12-18T10:19:52+00:00'
  map_kick_max_rad_s: 3.0
  map_speed_range_m_s:
  - 0.025
  - 1.0
  map_axes_values:
    caster_length: 0.02
  field: required_damping
  safety_factor: 1.5
  own_yaw_damping: 0.0
  map_dampings:
  - 0.07202148437499999
  - 0.084228515625
  - 0.12207031250000024
  - 0.40527343750000006
  - 0.5615234375
  - 0.6457519531249999
  - 0.6982421875
  - 0.728759765625
  - 0.74951171875
  - 0.7629394531249999
  - 0.7751464843749999
  clamped_speeds: []
  parameter_set: beregi_table1
  overrides:
    caster_length: 0.02
  command: shimmy schedule --from-map
speeds:
- 0.05
- 0.07500000000000001
- 0.1
- 0.125
- 0.15000000000000002
- 0.175
- 0.2
- 0.22500000000000003
- 0.25
- 0.275
- 0.3
dampings:
- 0.10803222656249997
- 0.1263427734375
- 0.18310546875000036
- 0.6079101562500001
- 0.84228515625
- 0.9686279296874998
- 1.04736328125
- 1.0931396484375
- 1.124267578125
- 1.1444091796874998
- 1.1627197265624998
