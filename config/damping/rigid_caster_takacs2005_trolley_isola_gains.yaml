provenance:
  model: rigid_caster
  method: least ||(k_p, omega_0 k_d)|| with k_p, k_d >= 0 and max Re(lambda) <= -target_decay
    of the closed loop T = -k_p psi(t - tau_c) - k_d psi'(t - tau_c) on the model's
    linearisation (delay lines by Chebyshev collocation, Breda, Maset and Vermiglio
    2005; Newton on D_cl)
  target_decay_1_s: 10.0
  loop_delay_s: 0.002
  own_yaw_damping: 0.0
  rightmost_real_1_s:
  - -10.010010456
  - -10.01
  - -10.01
  - -10.01
  - -10.01
  - -10.01
  - -10.01
  - -10.01
  - -10.010683493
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
- 0.13018093859775692
- 0.15503018670330618
- 0.17474073316690766
- 0.19656682170370854
- 0.2179634781889505
- 0.2391711317338164
- 0.26022374456325875
- 0.28110075774895293
- 0.30194551598943614
rate_gains:
- 0.0019335692369330908
- 0.0016727837957303303
- 0.001614563605366433
- 0.0014398721621428723
- 0.0012725312833322077
- 0.0011018781383662067
- 0.0009281998082240826
- 0.0007607567841243792
- 0.0005833193118033238
