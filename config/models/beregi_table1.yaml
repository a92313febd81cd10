name: beregi_table1
model: [delayed_tyre, brush_sliding]
source:
  paper: beregi2019brush
  where: "Table 1 (tyre, wheel and caster parameters); eqs (6), (7), (52); Figs 6-8"
notes: >
  Table 1 of the brush tyre paper: m = 5.236 kg, J_C = 0.164 kg m^2, l_C/l = 1, a = 0.04 m,
  k = 240000 N/m^2, F_z = 51.3651 N, mu = 0.6. The yaw inertia about the king pin is J_A = J_C + m l_C^2
  (eq (7)) with l_C = l (l_C/l = 1), so yaw_inertia is left at 0, which tells the models to compute
  J_A = cg_inertia + mass (cg_ratio caster_length)^2; it then follows the caster length as in the
  paper's (V, l) charts. No damping in Figs 6-8 (b_t = 0; Fig 10 uses yaw_damping = 0.61 N m s, give
  it as an override). Caster length 0.02 m and towing speed 0.35 m/s are Fig 7's violent-shimmy point
  (linearly unstable); Table 1 itself has no l or V. delayed_tyre takes all values except normal_load
  and friction_coefficient (it has no sliding); brush_sliding takes all of them.
parameters:
  caster_length: 0.02          # m       l (Fig 7)
  towing_speed: 0.35           # m/s     V (Fig 7, unstable range)
  contact_half_length: 0.04    # m       a
  tyre_stiffness: 240000.0     # N/m^2   k, lateral stiffness per unit length
  tyre_damping: 0.0            # N s/m^2 none in the brush paper
  yaw_damping: 0.0             # N m s/rad  b_t (Figs 6-8)
  yaw_inertia: 0.0             # kg m^2  0 = J_A from J_C + m (l_C)^2
  mass: 5.236                  # kg      m
  cg_inertia: 0.164            # kg m^2  J_C
  cg_ratio: 1.0                # 1       l_C / l
  normal_load: 51.3651         # N       F_z (brush_sliding)
  friction_coefficient: 0.6    # 1       mu (brush_sliding)
