name: trolley_front_casters_kick
description: >
  A shopping trolley's two front casters on one graph (namespaces front_left and front_right), both the
  thesis' trolley wheel (takacs2005thesis ch. 4, eq (113), set takacs2005_trolley) at l = 0.05 m
  towed at 5 m/s slowing to 4.5 m/s, where straight rolling is linearly stable but the Hopf
  bifurcation is subcritical (as rigid_caster_bistable_kick). The same kerb hits them differently:
  the left wheel gets 25 rad/s and grows into violent shimmy of about 1.5 rad at 2.6 Hz, the right
  wheel 5 rad/s, which decays. Dampers off, so each wheel shows its own kick only; each monitor
  judges its own wheel (WARN bistable; ERROR on the left once the shimmy is sustained).
duration: 10.0                # s
model: rigid_caster
parameter_set: takacs2005_trolley
initial_caster_angle: 0.0     # rad
speed_profile:                # [t s, towing speed m/s], both wheels (one trolley)
  - [0.0, 5.0]
  - [10.0, 4.5]
damper:                       # [t s, damper_node parameters]
  - [0.0, {mode: "off"}]
groups:                       # namespace and what differs: model, parameter_set, params, impulses, damper...
  - namespace: front_left
    impulses: [[1.0, 25.0]]   # [t s, caster-rate kick rad/s]: grows onto the shimmy cycle
  - namespace: front_right
    impulses: [[1.0, 5.0]]    # decays
