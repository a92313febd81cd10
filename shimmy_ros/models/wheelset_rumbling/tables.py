"""The wheelset rumbling model's tables (ice_rumbling): parameters, states, outputs, rim harmonics.

What :class:`~shimmy_ros.models.wheelset_rumbling.model.WheelsetRumbling` declares on the
:class:`~shimmy_ros.models.base.Model` interface, and the names of the rim-height harmonics (2.27)
of each wheel; the equations they enter are in :mod:`~shimmy_ros.models.wheelset_rumbling.model`.
"""

from __future__ import annotations

import math

from shimmy_ros.models.base import Parameter, Signal

N_HARMONICS = 10
SIDES = ("left", "right")


def harmonic_amplitude_name(order: int, side: str) -> str:
    """Return the parameter name of the rim-height amplitude of harmonic ``order`` on ``side``."""
    return f"wheel_harmonic_{order}_amplitude_{side}"


def harmonic_phase_name(order: int, side: str) -> str:
    """Return the parameter name of the rim-height phase of harmonic ``order`` on ``side``."""
    return f"wheel_harmonic_{order}_phase_{side}"


def _harmonic_parameters() -> tuple[Parameter, ...]:
    specs = []
    for side in SIDES:
        for n in range(1, N_HARMONICS + 1):
            specs.append(
                Parameter(
                    harmonic_amplitude_name(n, side),
                    "m",
                    0.0,
                    0.0,
                    1e-3,
                    description=f"amplitude A of the rim-height term A cos({n} phi + psi), {side} wheel",
                )
            )
            specs.append(
                Parameter(
                    harmonic_phase_name(n, side),
                    "rad",
                    0.0,
                    -2.0 * math.pi,
                    2.0 * math.pi,
                    description=f"phase psi of the rim-height term of order {n}, {side} wheel",
                )
            )
    return tuple(specs)


PARAMETERS = (
    Parameter("towing_speed", "m/s", 72.22, 0.0, 150.0, description="vehicle speed v"),
    Parameter("wheel_radius", "m", 0.46, 0.1, 1.0, description="rolling radius R of the wheels"),
    Parameter("wheelset_mass", "kg", 1800.0, 0.0, 1e4, True, description="unsprung wheelset mass M"),
    Parameter(
        "wheelset_roll_inertia", "kg m^2", 950.0, 0.0, 1e4, True, description="J_x about the track axis"
    ),
    Parameter("contact_half_distance", "m", 0.75, 0.0, 2.0, True, description="b_0, half contact spacing"),
    Parameter("primary_half_distance", "m", 1.0, 0.0, 3.0, True, description="b_p, half primary spacing"),
    Parameter("primary_stiffness", "N/m", 1e6, 0.0, 1e9, description="k_p per wheel"),
    Parameter("primary_damping", "N s/m", 5e3, 0.0, 1e7, description="c_p per wheel"),
    Parameter("hertz_contact_stiffness", "N/m", 1.2151e9, 0.0, 1e11, True, description="linearised k_H"),
    Parameter("static_wheel_load", "N", 60e3, 0.0, 1e6, True, description="static contact force P"),
    Parameter(
        "wheelset_stiffness", "N/m", 1.963832e9, 0.0, 1e12, True, description="in-phase flexibility k_w"
    ),
    Parameter(
        "wheelset_relaxation_time", "s", 1.623946e-4, 0.0, 1e-2, True, description="eta, c_w = eta k_w"
    ),
    Parameter(
        "track_foundation_stiffness",
        "N/m^2",
        8.214327e8,
        0.0,
        1e11,
        True,
        description="Winkler k_rw per rail",
    ),
    Parameter(
        "track_foundation_damping", "N s/m^2", 3.761261e5, 0.0, 1e8, description="Winkler b_rw per rail"
    ),
    Parameter("rail_bending_stiffness", "N m^2", 6.3804e6, 0.0, 1e9, True, description="EI of one rail"),
    Parameter("rail_mass_per_length", "kg/m", 60.21, 0.0, 1e3, True, description="rho A of one rail"),
    Parameter("sleeper_spacing", "m", 0.6, 0.0, 5.0, True, description="L_s"),
    Parameter(
        "sleeper_excitation_amplitude",
        "m",
        0.0,
        0.0,
        1e-3,
        description="a_s of the sleeper-passing input",
    ),
    *_harmonic_parameters(),
)

STATES = (
    Signal("wheel_displacement_left", "m", "wheelset at the left wheel plane, downward"),
    Signal("wheel_displacement_right", "m", "wheelset at the right wheel plane, downward"),
    Signal("wheel_velocity_left", "m/s", "rate of wheel_displacement_left"),
    Signal("wheel_velocity_right", "m/s", "rate of wheel_displacement_right"),
    Signal("rail_displacement_left", "m", "left rail under the contact, downward"),
    Signal("rail_displacement_right", "m", "right rail under the contact, downward"),
    Signal("rail_velocity_left", "m/s", "rate of rail_displacement_left"),
    Signal("rail_velocity_right", "m/s", "rate of rail_displacement_right"),
    Signal(
        "wheelset_deflection", "m", "in-phase elastic deflection delta between wheelset mass and contacts"
    ),
    Signal("wheel_rotation_angle", "rad", "phi, material angle of the rim at the contact; phi' = v/R"),
    Signal("track_position", "m", "s, distance travelled; s' = v"),
)

OUTPUTS = (
    Signal("wheel_displacement_left", "m", "wheelset at the left wheel plane, downward"),
    Signal("wheel_displacement_right", "m", "wheelset at the right wheel plane, downward"),
    Signal("bogie_force_left", "N", "dynamic primary-suspension force F_b on the bogie, left, downward"),
    Signal("bogie_force_right", "N", "dynamic primary-suspension force F_b on the bogie, right"),
    Signal("bogie_force_total", "N", "sum of both sides' dynamic bogie forces"),
    Signal("contact_force_left", "N", "total wheel-rail normal force P + k_H (...), left"),
    Signal("contact_force_right", "N", "total wheel-rail normal force, right"),
    Signal("rim_height_left", "m", "rim-height input e_L at the contact (harmonics + sleepers)"),
    Signal("rim_height_right", "m", "rim-height input e_R at the contact"),
)
