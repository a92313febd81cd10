name: towed_wheel_figs9_11
model: towed_wheel
source: {paper: antali_towed, where: "Sect. 6.2, text before Figs 9-11"}
notes: >
  All seven values are printed in the text of Sect. 6.2 ("L = 0.4 m, N = 18.75 N, m_x = 0.5 kg,
  m_y = 1.458 kg, mu = 0.8, c_x = c_y = 100 Ns/m, v = 10 m/s"), read directly, no conversion. The paper
  uses them with the nonlinear creep law (21) for Figs 9-11 and relates the caster angles psi = 0.024,
  0.048, 0.096 rad to scenarios 1-3 of the Coulomb analysis; a parameter set cannot select the law, so
  create_model gives the Coulomb model (the default) and TowedWheel(params, contact_law="nonlinear_creep")
  or model.with_contact_law("nonlinear_creep") gives the figures' law. Derived: psi_T = mu N L/(v^2 m_y)
  = 0.04115 rad (57), psi_P = mu N L/(v^2 m_hat) = 0.07885 rad (56), 1/m_hat = 1/m_x - 1/m_y. The paper
  has a rigid towing point, so the king-pin compliance is off (stiffness 0) and lateral_mass /
  caster_first_moment are not used.
parameters:
  caster_length: 0.4             # m
  towing_speed: 10.0             # m/s
  normal_load: 18.75             # N
  equivalent_mass_x: 0.5         # kg   (m_x = J_Cy/R^2)
  equivalent_mass_y: 1.458       # kg   (m_y = J_Az/L^2)
  friction_coefficient: 0.8      # 1
  creep_coefficient_x: 100.0     # N s/m
  creep_coefficient_y: 100.0     # N s/m
  kingpin_lateral_stiffness: 0.0 # N/m  (0 = rigid towing point, as in the paper)
  kingpin_lateral_damping: 0.0   # N s/m
