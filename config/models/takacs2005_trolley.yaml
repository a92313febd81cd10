name: takacs2005_trolley
model: rigid_caster
source:
  paper: takacs2005thesis
  where: "eq (113), ch. 4.1.4 (shopping-trolley wheel); speed of Figs 29-31, 37-53; l_cr of eq (87)"
notes: >
  Masses, inertias, radius, caster CG distance and king-pin stiffness are eq (113) as printed (the
  extraction is legible there: m_w = 0.3519 kg, theta_wy = 4.63e-5, theta_wz = 2.38e-5 kg m^2, R = 0.04 m,
  m_c = 0.0668 kg, l_c = 0.012 m, theta_cz = 3.48e-6 kg m^2, s = 100 N/m). They give the thesis' undamped
  critical caster length l_cr = (m_c l_c^2 + theta_wz + theta_cz)/(m_c l_c) = 0.046032 m (printed 0.04603)
  and Hopf frequency 45.0 rad/s. The thesis uses the caster length l only as a bifurcation parameter
  (Figs 24-31 span 0-0.35 m, Figs 54-55 0-0.1 m) and fixes no value; 0.05 m is chosen inside those ranges,
  just above l_cr, where straight rolling is linearly stable but, the Hopf bifurcation being subcritical,
  a perturbation above about 0.12 rad (from rest) grows into violent shimmy (the bistable situation of Figs 54-55).
  The towing speed 5 m/s is that of Figs 29-31 and 37-53. (113) is the undamped system: lateral_damping,
  yaw_damping and kingpin_friction_torque are 0 (the thesis' damped figures use k = 0.05-5 N s/m).
  normal_load and friction_coefficient are not in the thesis (added to show when the rolling constraint
  needs more force than friction can give): 50 N is a quarter of the weight of a ~20 kg loaded
  shopping trolley, mu = 0.6 a rubber/polyurethane wheel on a floor.
parameters:
  caster_length: 0.05          # m    l (chosen, see notes)
  towing_speed: 5.0            # m/s  v (Figs 29-31, 37-53)
  lateral_stiffness: 100.0     # N/m  s
  lateral_damping: 0.0         # N s/m  k
  yaw_damping: 0.0             # N m s/rad
  kingpin_friction_torque: 0.0 # N m
  wheel_mass: 0.3519           # kg   m_w
  wheel_spin_inertia: 4.63e-5  # kg m^2  theta_wy
  wheel_yaw_inertia: 2.38e-5   # kg m^2  theta_wz
  wheel_radius: 0.04           # m    R
  caster_mass: 0.0668          # kg   m_c
  caster_cg_distance: 0.012    # m    l_c
  caster_yaw_inertia: 3.48e-6  # kg m^2  theta_cz
  normal_load: 50.0            # N    (assumed, see notes)
  friction_coefficient: 0.6    # 1    (assumed, see notes)
