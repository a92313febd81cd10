"""The towed wheel's tables (antali_towed): its contact laws, parameters, states and outputs.

What :class:`~shimmy_ros.models.towed_wheel.model.TowedWheel` declares on the
:class:`~shimmy_ros.models.base.Model` interface: names, units, defaults, ranges and the paper's
symbols; the equations they enter are in the class docstring.
"""

from __future__ import annotations

import math

from shimmy_ros.models.base import Parameter, Signal

CONTACT_LAWS = ("coulomb", "linear_creep", "nonlinear_creep")

PARAMETERS = (
    Parameter(
        "caster_length",
        "m",
        0.4,
        0.0,
        math.inf,
        low_open=True,
        description="L, king pin to contact point",
    ),
    Parameter("towing_speed", "m/s", 10.0, 0.0, math.inf, description="v, constant forward speed of A"),
    Parameter("normal_load", "N", 18.75, 0.0, math.inf, low_open=True, description="N, wheel load"),
    Parameter(
        "equivalent_mass_x",
        "kg",
        0.5,
        0.0,
        math.inf,
        low_open=True,
        description="m_x = J_Cy/R^2, wheel spin inertia reduced to the contact point (13)",
    ),
    Parameter(
        "equivalent_mass_y",
        "kg",
        1.458,
        0.0,
        math.inf,
        low_open=True,
        description="m_y = J_Az/L^2, yaw inertia about the king pin reduced to the contact (13)",
    ),
    Parameter(
        "friction_coefficient",
        "1",
        0.8,
        0.0,
        5.0,
        low_open=True,
        description="mu, Coulomb friction coefficient (static = kinetic), also the creep saturation",
    ),
    Parameter(
        "creep_coefficient_x",
        "N s/m",
        100.0,
        0.0,
        math.inf,
        low_open=True,
        description="c_x, longitudinal creep coefficient (18), (21)",
    ),
    Parameter(
        "creep_coefficient_y",
        "N s/m",
        100.0,
        0.0,
        math.inf,
        low_open=True,
        description="c_y, lateral creep coefficient (18), (21)",
    ),
    Parameter(
        "kingpin_lateral_stiffness",
        "N/m",
        0.0,
        0.0,
        math.inf,
        description="k, lateral king-pin spring; 0 = rigid towing point (the paper's model)",
    ),
    Parameter(
        "kingpin_lateral_damping",
        "N s/m",
        0.0,
        0.0,
        math.inf,
        description="b, lateral king-pin damper; needs kingpin_lateral_stiffness > 0",
    ),
    Parameter(
        "lateral_mass",
        "kg",
        2.327,
        0.0,
        math.inf,
        low_open=True,
        description="m, caster + wheel mass moving with the elastic king pin (only if k > 0)",
    ),
    Parameter(
        "caster_first_moment",
        "kg m",
        0.6654,
        description=(
            "S, first mass moment of caster + wheel about the king pin, positive behind it (only if k > 0)"
        ),
    ),
)

STATES = (
    Signal("caster_angle", "rad", "psi, caster angle from the towing direction (counter-clockwise)"),
    Signal("caster_rate", "rad/s", "psi', kept equal to (-v sin psi + q' cos psi - u_y)/L"),
    Signal("slip_velocity_x", "m/s", "u_x, contact-point slip velocity along the caster (8)"),
    Signal("slip_velocity_y", "m/s", "u_y, contact-point slip velocity across the caster (8)"),
    Signal("kingpin_displacement", "m", "q, lateral king-pin displacement (only if k > 0)"),
    Signal("kingpin_velocity", "m/s", "q', lateral king-pin velocity (only if k > 0)"),
)

OUTPUTS = (
    Signal("friction_force_x", "N", "T_x on the wheel (rolling: the constraint force)"),
    Signal("friction_force_y", "N", "T_y on the wheel (rolling: the constraint force)"),
    Signal("friction_utilisation", "1", "|T|/(mu N); <= 1 while rolling, 1 when Coulomb-slipping"),
    Signal("rolling", "1", "1 rolling, 0 slipping (creep laws: always 0)"),
    Signal("slip_speed", "m/s", "|u|"),
    Signal("friction_power", "W", "T . u, power of the friction force (<= 0: dissipation)"),
    Signal("road_power", "W", "-v T . X, power the moving road feeds in (vehicle frame)"),
    Signal("energy", "J", "kinetic energy in the vehicle frame + king-pin spring energy"),
    Signal("kingpin_force", "N", "-k q - b q', lateral king-pin force on the caster"),
)
