provenance:
  model: rigid_caster
  method: safety_factor * max(required_damping - own yaw_damping, 0) from the risk
    map, speeds outside its speed axis clamped to its ends
  map_file: config/maps/rigid_caster_takacs2005_trolley.nc
  map_sha256: 870bab97d01b9a0206305e920fa25c7783de2ec78ab2888eff335aee0094cf89
  map_parameter_hash: 05fc35e0653177556e71b36f10f2a9c74c096ec224499363a6389bd228493b09
  map_created: '2026-12-18T08:24:48+00:00'
  map_kick_max_rad_s: 10.0
  map_speed_range_m_s:
  - 0.5
  - 8.0
  map_axes_values:
    caster_length: 0.05
  field: required_damping
  safety_factor: 1.5
  own_yaw_damping: 0.0
  map_dampings:
  - 0.0012207031250005768
  - 0.0012207031250005779
  - 0.0012207031250005746
  - 0.0012207031250005768
  - 0.001220703125
  - 0.001220703125
  - 0.0012207031250005746
  - 1.0842021724855044e-18
  - 1.0842021724855044e-18
  - 5.702903427273753e-16
  - 5.702903427273753e-16
  - 5.670377362099188e-16
  - 5.648693318649478e-16
  - 5.637851296924623e-16
  - 5.670377362099188e-16
  - 5.583641188300348e-16
  clamped_speeds: []
  parameter_set: takacs2005_trolley
  overrides:
    caster_length: 0.05
  command: shimmy schedule --from-map
speeds:
- 0.5
- 1.0
- 1.5
- 2.0
- 2.5
- 3.0
- 3.5
- 4.0
- 4.5
- 5.0
- 5.5
- 6.0
- 6.5
- 7.0
- 7.5
- 8.0
dampings:
- 0.0018310546875008652
- 0.001831054687500867
- 0.001831054687500862
- 0.0018310546875008652
- 0.0018310546875
- 0.0018310546875
- 0.001831054687500862
- 1.6263032587282567e-18
- 1.6263032587282567e-18
- 8.55435514091063e-16
- 8.55435514091063e-16
- 8.505566043148782e-16
- 8.473039977974217e-16
- 8.456776945386935e-16
- 8.505566043148782e-16
- 8.375461782450522e-16
