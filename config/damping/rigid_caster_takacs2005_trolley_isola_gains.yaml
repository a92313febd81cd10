provenance:
  model: rigid_caster
  method: least ||(k_p, omega_0 k_d)|| with k_p, k_d >= 0 and max Re(lambda) <= -target_decay
    of the closed loop T = -k_p psi(t - tau_c) - k_d psi'(t - tau_c) on the model's
    linearisation (delay lines by Chebyshev collocation, Breda, Maset and Vermiglio
    2005; Newton on D_cl)
  target_decay_1_s: 15.0
  loop_delay_s: 0.02
  own_yaw_damping: 0.0
  rightmost_real_1_s:
  - -15.015
  - -15.015
  - -15.01500209
  - -15.015000002
  - -15.015000007
  - -15.015
  - -15.015464721
  - -15.016159377
  - -15.015076093
  open_loop_rightmost_real_1_s:
  - -3.379103653
  - -3.337192813
  - -3.290949854
  - -3.24520078
  - -3.202171536
  - -3.162704218
  - -3.12694977
  - -3.094737587
  - -3.065765315
  frequency_rad_s:
  - 43.622534829
  - 43.523572582
  - 43.448210667
  - 43.390870329
  - 43.346979879
  - 43.313073102
  - 43.286603059
  - 43.265716759
  - 43.249065051
  unreached_speeds: []
  parameter_set: takacs2005_trolley_isola
  overrides: {}
  command: shimmy schedule --gains
speeds:
- 3.0
- 3.5
- 4.0
- 4.5
- 5.0
- 5.5
- 6.0
- 6.5
- 7.0
angle_gains:
- 0.0666906091142148
- 0.09763283139943237
- 0.12817750488531293
- 0.15846300615962813
- 0.1888743341145875
- 0.218510037663592
- 0.2484690160577182
- 0.27855105001439345
- 0.3082544391783269
rate_gains:
- 0.0038658575892455927
- 0.004199844005057323
- 0.004521498692628923
- 0.004834468003494553
- 0.005135111309277512
- 0.005443575889003063
- 0.005740090432114824
- 0.006028754632282237
- 0.006321195906453581
