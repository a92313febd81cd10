name: ice_stiff_track
model: wheelset_rumbling
source:
  paper: ice_rumbling
  where: "sec. 3, Figs 7-8 (lambda_4 = -44.7 + 630.5j, lambda_5 = -62.8 + 719.0j 1/s, new stiff DB track), Fig 10 (h = 20 um cos(n phi) on wheel 1), sec. 2 (P = 60 kN, R = 0.46 m, v = 72.22 m/s, sleepers 0.6 m)"
notes: >
  The paper gives only the two eigenvalues, P ~ 60 kN, R = 0.46 m, v = 260 km/h and the sleeper
  distance; every other value below is an assumption or a calibration, as follows.
  (1) Physical estimates (not in the paper): wheelset_mass 1800 kg (ICE unsprung mass per wheelset,
  as given in the task brief); wheelset_roll_inertia 950 kg m^2 from component masses of an ICE
  trailer wheelset: two 920 mm wheels 2 x 340 kg at +-0.75 m (383 + 48 own inertia), axle boxes
  2 x 120 kg at +-1.0 m (240), axle 400 kg over 2.2 m (161), three 640 mm brake discs 3 x 115 kg
  (55), other unsprung parts near the boxes (~60) -> about 950 kg m^2 (+-10 %); in-phase mass per
  side M/2 = 900 kg, anti-phase J/(2 b0^2) = 844 kg. contact_half_distance 0.75 m (1.500 m between
  nominal contact circles of standard gauge), primary_half_distance 1.0 m (axle-box spacing 2.0 m).
  primary_stiffness 1 MN/m per wheel (task brief); primary_damping 5 kN s/m per wheel: an
  effective value near 100 Hz (nominal hydraulic primary dampers have 10-20 kN s/m, but their rubber
  end mounts take over at 100 Hz).
  hertz_contact_stiffness 1.2151e9 N/m: Hertz theory (hertz_contact_stiffness() in the module) for
  P = 60 kN, wheel = cone of rolling radius 0.46 m, rail head = cylinder of crown radius 0.30 m
  (60E1/UIC60), E = 210 GPa, nu = 0.3: contact ellipse 12.1 x 9.1 mm, approach 74.1 um,
  k_H = 1.5 P/delta. Rail 60E1: I = 3038.3 cm^4 -> EI = 6.3804e6 N m^2, 60.21 kg/m.
  (2) Calibrated with calibrate_to_paper() so that the model's two vertical roots equal lambda_4 and
  lambda_5 exactly (4 equations, 4 unknowns): track_foundation_stiffness k_rw = 8.214327e8 N/m^2
  (= 493 kN/mm per rail seat at 0.6 m, the stiff rail pads of the new DB lines), track_foundation_damping
  b_rw = 3.761261e5 N s/m^2, wheelset_stiffness k_w = 1.963832e9 N/m (in-phase contact flexibility of the
  flexible wheelset: symmetric axle bending under the brake-disc inertia; the anti-phase roll pattern is
  taken rigid), wheelset_relaxation_time eta = 1.623946e-4 s (the paper's material law
  sigma = E (1 + eta d/dt) eps applied to k_w). Point values seen by a wheel: k_t = 6.897e8 N/m,
  c_t = 2.369e5 N s/m, m_t = 37.9 kg of rail.
  Which results depend on the assumptions: lambda_4, lambda_5 are reproduced whatever the physical
  estimates are (the calibrated four absorb them), but the calibrated values, the soft-track roots,
  the absolute forces and the P1 (~1 kHz) roots change with M, J_x, k_H, c_p. Why the in-phase mode
  gets the flexibility and its damping: with the track damper alone the anti-phase/in-phase damping
  ratio comes out ~1.4, the paper's is 1.23; an in-phase-only damped flexibility fixes it and makes
  the two modes merge on soft track (Fig 9) because J_x/(2 b0^2) is close to M/2. The stiff-track
  bogie-force peak exceeds the soft one (Fig 10) only for primary_damping above about 2 kN s/m
  (F_b ~ c_p omega z near 100 Hz). Excitation: the paper's Fig 10 example, 20 um fifth harmonic on
  wheel 1 (= left); sleepers off.
parameters:
  towing_speed: 72.22                      # m/s    (260 km/h, the measured case)
  wheel_radius: 0.46                       # m
  wheelset_mass: 1800.0                    # kg
  wheelset_roll_inertia: 950.0             # kg m^2
  contact_half_distance: 0.75              # m
  primary_half_distance: 1.0               # m
  primary_stiffness: 1.0e6                 # N/m    per wheel
  primary_damping: 5.0e3                   # N s/m  per wheel
  hertz_contact_stiffness: 1.2151e9        # N/m
  static_wheel_load: 60.0e3                # N
  wheelset_stiffness: 1.963832e9           # N/m    calibrated
  wheelset_relaxation_time: 1.623946e-4    # s      calibrated
  track_foundation_stiffness: 8.214327e8   # N/m^2  calibrated (per rail)
  track_foundation_damping: 3.761261e5     # N s/m^2 calibrated (per rail)
  rail_bending_stiffness: 6.3804e6         # N m^2
  rail_mass_per_length: 60.21              # kg/m
  sleeper_spacing: 0.6                     # m
  sleeper_excitation_amplitude: 0.0        # m
  wheel_harmonic_5_amplitude_left: 20.0e-6 # m      Fig 10: h = 20 um cos(5 phi) on wheel 1
  wheel_harmonic_5_phase_left: 0.0         # rad
