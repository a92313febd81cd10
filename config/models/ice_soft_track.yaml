name: ice_soft_track
model: wheelset_rumbling
source:
  paper: ice_rumbling
  where: "sec. 3, Fig 9 (soft track: the mainly vertical modes close together near 70 Hz) and Fig 10 curve 1; wheelset as in ice_stiff_track"
notes: >
  Same wheelset, primary suspension, contact and rail as ice_stiff_track (see its notes for the
  sources and the calibration). The paper gives no Winkler values for the old soft track and its
  Fig 9 varies k_rw and b_rw together; here both are the stiff-track values times 0.2
  (k_rw = 1.642865e8 N/m^2 = 99 kN/mm per rail seat at 0.6 m, a ballasted track with soft pads;
  b_rw = 7.522521e4 N s/m^2, the same ratio b_rw/k_rw = 4.58e-4 s). The factor is a round choice, not
  fitted; it puts the two vertical roots at 66.3 and 71.2 Hz (paper: "close together ... about 70 Hz").
  Keeping b_rw at the stiff value instead would give damping ratios ~0.3 and a peak wider than the
  stiff one, contrary to Fig 10, so the proportional scaling is part of the assumption.
  Excitation as in Fig 10: 20 um fifth harmonic on wheel 1 (= left).
parameters:
  towing_speed: 72.22                      # m/s
  wheel_radius: 0.46                       # m
  wheelset_mass: 1800.0                    # kg
  wheelset_roll_inertia: 950.0             # kg m^2
  contact_half_distance: 0.75              # m
  primary_half_distance: 1.0               # m
  primary_stiffness: 1.0e6                 # N/m
  primary_damping: 5.0e3                   # N s/m
  hertz_contact_stiffness: 1.2151e9        # N/m
  static_wheel_load: 60.0e3                # N
  wheelset_stiffness: 1.963832e9           # N/m
  wheelset_relaxation_time: 1.623946e-4    # s
  track_foundation_stiffness: 1.642865e8   # N/m^2  0.2 x stiff track
  track_foundation_damping: 7.522521e4     # N s/m^2 0.2 x stiff track
  rail_bending_stiffness: 6.3804e6         # N m^2
  rail_mass_per_length: 60.21              # kg/m
  sleeper_spacing: 0.6                     # m
  sleeper_excitation_amplitude: 0.0        # m
  wheel_harmonic_5_amplitude_left: 20.0e-6 # m
  wheel_harmonic_5_phase_left: 0.0         # rad
