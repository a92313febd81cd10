name: takacs2005_trolley_isola
model: rigid_caster
source:
  paper: takacs2005thesis
  where: "eq (113), ch. 4.1.4 (shopping-trolley wheel) with lateral damping k; isolas of ch. 4, Figs 40-47"
notes: >
  The trolley of takacs2005_trolley (eq (113)) with the tyre's lateral damping k = 0.28 N s/m, inside
  the thesis' damped range (k = 0.05-5 N s/m). At 5 m/s the branch of periodic orbits from the
  subcritical Hopf point pinches off at k = 0.2688 N s/m (the isola's birth, continued in
  test_continuation.py): above it an isola of large cycles (about 1 rad) floats over the linearly
  stable caster lengths from about 0.05 m, disconnected from any Hopf point, so straight rolling is
  linearly stable and no linear analysis sees the shimmy that a hard enough hit (a kerb) starts there.
  Only k differs from takacs2005_trolley; the caster length 0.06 m is chosen inside the isola.
parameters:
  caster_length: 0.06          # m    l (chosen inside the isola, see notes)
  towing_speed: 5.0            # m/s  v (Figs 29-31, 37-53)
  lateral_stiffness: 100.0     # N/m  s
  lateral_damping: 0.28        # N s/m  k (above the isola's birth at 0.2688, see notes)
  yaw_damping: 0.0             # N m s/rad
  kingpin_friction_torque: 0.0 # N m
  wheel_mass: 0.3519           # kg   m_w
  wheel_spin_inertia: 4.63e-5  # kg m^2  theta_wy
  wheel_yaw_inertia: 2.38e-5   # kg m^2  theta_wz
  wheel_radius: 0.04           # m    R
  caster_mass: 0.0668          # kg   m_c
  caster_cg_distance: 0.012    # m    l_c
  caster_yaw_inertia: 3.48e-6  # kg m^2  theta_cz
  normal_load: 50.0            # N    (assumed, as takacs2005_trolley)
  friction_coefficient: 0.6    # 1    (assumed, as takacs2005_trolley)
