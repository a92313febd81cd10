name: creep_brush_table1
model: creep_tyre
source:
  paper: wheelshimmy_review
  where: >
    model: review section 3 (creep force models, Fig. 3); values derived from beregi2019brush, Table 1
    (m, J_C, l_C/l, a, k, F_z, mu) and its eq (6) (parabolic pressure)
notes: >
  The review gives the creep-force equations but no parameter table, so this set is derived from the brush
  tyre paper's Table 1 (m = 5.236 kg, J_C = 0.164 kg m^2, l_C/l = 1, a = 0.04 m, k = 240000 N/m^2,
  F_z = 51.3651 N, mu = 0.6). Cornering stiffness C_alpha = 2 k a^2 = 768 N/rad (brush with uniform
  stiffness k per unit length, all points sticking). Relaxation length sigma = a = 0.04 m: after a step in
  slip angle the rigid-carcass brush builds its force as k alpha (2 a s - s^2/2) over the rolled distance
  s < 2a; the first-order lag C_alpha alpha (1 - exp(-s/sigma)) with the same initial rate has sigma = a.
  So l_cr = a + sigma = 0.08 m. Pneumatic trail at zero slip t0 = a/3 (brush, any pressure distribution).
  The shape factors are least-squares fits (alpha = 0 .. 3 alpha_sl, alpha_sl = 3 mu F_z / C_alpha =
  0.1204 rad) to Fiala's brush characteristics for the parabolic pressure of eq (6):
  F_y = mu F_z (1 - (1-u)^3), M_z = mu F_z a u (1-u)^3, u = min(C_alpha alpha / (3 mu F_z), 1).
  Magic-Formula F_y with B = C_alpha/(C mu F_z): C = 1.193, E = 0.0478 (rms error 1.4 %, max 4.0 % of
  mu F_z; peak mu F_z at 1.58 alpha_sl, 0.99 mu F_z at 3 alpha_sl). Trail t = t0 cos(C_t atan(B_t alpha)):
  B_t = 62.18 1/rad, C_t = 1.053 (M_z rms error 11 %, max 22 % of the brush's peak moment 0.105 mu F_z a:
  the brush moment drops to zero at alpha_sl, which the smooth form only approximates; beyond 1.7 alpha_sl
  the trail turns slightly negative, at most 8 % of t0, like measured tyres). J_A = J_C + m l^2 (centre of
  mass at the wheel centre, l_C/l = 1). Caster length 0.1 m and towing speed 1 m/s are choices (the brush
  paper's Figs 7-8 use l = 0.02 and 0.2 m and speeds below about 1.5 m/s): stable straight rolling 25 %
  above l_cr. No king-pin damping (the review's l_cr = a + sigma is for zero damping).
parameters:
  caster_length: 0.1            # m      l (chosen, see notes)
  towing_speed: 1.0             # m/s    v (chosen)
  contact_half_length: 0.04     # m      a
  relaxation_length: 0.04       # m      sigma = a (derived)
  mass: 5.236                   # kg     m
  cg_inertia: 0.164             # kg m^2 J_C, about the centre of mass
  yaw_damping: 0.0              # N m s/rad  b
  cornering_stiffness: 768.0    # N/rad  C_alpha = 2 k a^2
  normal_load: 51.3651          # N      F_z
  friction_coefficient: 0.6     # 1      mu
  mf_shape_factor: 1.193        # 1      C (fit)
  mf_curvature_factor: 0.0478   # 1      E (fit)
  pneumatic_trail: 0.0133333    # m      t0 = a/3
  trail_decay_factor: 62.18     # 1/rad  B_t (fit)
  trail_shape_factor: 1.053     # 1      C_t (fit)
