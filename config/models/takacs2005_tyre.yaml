name: takacs2005_tyre
model: delayed_tyre
source:
  paper: takacs2005thesis
  where: "ch. 3.2.4 (parameters of the simulation of Fig 11), eqs (9), (26)-(30), Table 2"
notes: >
  The thesis' parameter line (section 3.2.4) is garbled in the extraction; it reads
  l = 0.023 m, 2a = 0.119 m, c = 230459 N/m^2, theta_A = 0.33780 kg m^2 (labels 'l', 'a', '2A' are
  split from their values). These give the natural frequency (27)
  alpha = sqrt(c/theta_A (2a^3/3 + 2 a l^2)) = 11.78 1/s = 1.875 Hz, 1.3 % below the printed
  11.93 1/s = 1.899 Hz; the printed value is reproduced by l = 0.0240 m, so the printed l is
  probably rounded. Values are kept as printed (the test checks the 1.3 % agreement). theta_A is the
  measured yaw inertia about the king pin, so yaw_inertia is given directly. Tyre damping: the
  simulation of Figs 9-11 runs at relative damping D = 0.02 (29): D = p alpha / 2 with p = c_d / c,
  so c_d = 2 D c / alpha = 782.6 N s/m^2 with alpha = 11.78 1/s (the measured Table 2 values for
  2a = 0.112 / 0.133 m are 1077 / 764 N s/m^2). Towing speed 0.5 km/h = 0.1389 m/s is the treadmill's
  minimum speed (section 3.3.5); the thesis gives no single speed for this set. No king-pin damper.
parameters:
  caster_length: 0.023          # m       l
  towing_speed: 0.1389          # m/s     0.5 km/h (treadmill minimum)
  contact_half_length: 0.0595   # m       a = 0.119 / 2
  tyre_stiffness: 230459.0      # N/m^2   c (thesis' name)
  tyre_damping: 782.6           # N s/m^2 thesis' k, from D = 0.02
  yaw_damping: 0.0              # N m s/rad
  yaw_inertia: 0.3378           # kg m^2  theta_A
