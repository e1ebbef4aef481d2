"""Pieces shared by the rigid-kite models (KiteSurf, KiteAcrobat, KiteFlex, KiteElastic).

* parameter schema entries: mass, geometry and inertia of a kite, LAKSA's twelve
  stability derivatives, the flight limits and the environment;
* LAKSA's dimensionless groups of a kite and of the environment, and the wind field;
* the energies of a rigid kite and the tensions of a pair of inextensible lines;
* the named outputs every rigid kite on lines reports (position, attitude, flow angles,
  aerodynamic force and moment...).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca

from ..mechanics import aero as aero_mod
from ..mechanics.drawing import wing_outline_output
from ..mechanics.rotations import euler_321
from ..mechanics.tether import two_line_tensions
from ..mechanics.wind import wind_velocity
from ..parameters import ParameterSpec

_P = ParameterSpec


def rigid_kite_specs(prefix: str = "kite.", mass: str = "kite mass m") -> tuple[ParameterSpec, ...]:
    """Chord, span, mass, drawing sizes, reference surface and inertia tensor entries.

    Parameters
    ----------
    prefix
        Table of the entries (``"kite."``; ``""`` for per-kite tables).
    mass
        Description of the mass entry.
    """
    return (
        _P(f"{prefix}chord", "m", "mean aerodynamic chord c", 0, positive=True),
        _P(f"{prefix}span", "m", "span b", 0, positive=True),
        _P(f"{prefix}mass", "kg", mass, 0, positive=True),
        _P(f"{prefix}height", "m", "kite height h (drawing only)", 0),
        _P(f"{prefix}tip_height", "m", "z-distance from G to the tips h_g (drawing only)", 0),
        _P(f"{prefix}area", "m^2", "reference surface S", 0, positive=True),
        *inertia_specs(prefix, "x_B"),
    )


def inertia_specs(prefix: str = "kite.", axes: str = "x_B") -> tuple[ParameterSpec, ...]:
    """Principal moments and the xz product of inertia (LAKSA's sign: ``+Ixz`` in the
    tensor); ``axes`` names the body x axis in the descriptions."""
    a = axes[-1]
    return (
        _P(f"{prefix}Ix", "kg m^2", f"moment of inertia about x_{a}", 0, positive=True),
        _P(f"{prefix}Iy", "kg m^2", f"moment of inertia about y_{a}", 0, positive=True),
        _P(f"{prefix}Iz", "kg m^2", f"moment of inertia about z_{a}", 0, positive=True),
        _P(f"{prefix}Ixz", "kg m^2", "off-diagonal entry of the inertia tensor (LAKSA sign: +Ixz)"),
    )


#: LAKSA's constant stability derivatives (dimensionless): name and description
STABILITY_DERIVATIVES: tuple[tuple[str, str], ...] = (
    ("Cx0", "CX at zero alpha"),
    ("Cxalpha", "dCX/dalpha (per rad)"),
    ("Cybeta", "dCY/dbeta (per rad)"),
    ("Cz0", "CZ at zero alpha"),
    ("Czalpha", "dCZ/dalpha (per rad)"),
    ("Clbeta", "dCl/dbeta (per rad)"),
    ("Clp", "dCl/dp~"),
    ("Cm0", "Cm at zero alpha"),
    ("Cmalpha", "dCm/dalpha (per rad)"),
    ("Cmq", "dCm/dq~"),
    ("Cnbeta", "dCn/dbeta (per rad)"),
    ("Cnr", "dCn/dr~"),
)

#: the control derivatives of LAKSA's rigid kites with control surfaces (per rad)
CONTROL_DERIVATIVES: tuple[tuple[str, str], ...] = (
    ("Cydelta_r", "dCY/ddelta_r"),
    ("Cmdelta_e", "dCm/ddelta_e"),
    ("Cldelta_a", "dCl/ddelta_a"),
    ("Cldelta_r", "dCl/ddelta_r"),
)


def stability_derivative_specs(prefix: str = "aero.") -> tuple[ParameterSpec, ...]:
    """LAKSA's constant stability derivatives (rates normalised as in LAKSA, ``~``)."""
    return tuple(_P(f"{prefix}{name}", "-", text) for name, text in STABILITY_DERIVATIVES)


def control_derivative_specs(prefix: str = "aero.", cy_note: str = "") -> tuple[ParameterSpec, ...]:
    """The control derivatives of LAKSA's rigid kites with control surfaces (per rad of
    deflection); ``cy_note`` is added to the description of ``Cydelta_r``."""
    return tuple(
        _P(f"{prefix}{name}", "-", text + (cy_note if name == "Cydelta_r" else ""))
        for name, text in CONTROL_DERIVATIVES
    )


def flight_limit_specs(prefix: str = "aero.") -> tuple[ParameterSpec, ...]:
    """The reference speed of the rate normalisation and the stall and sideslip limits."""
    return (
        _P(f"{prefix}reference_speed", "m/s", "reference speed V_ref scaling p, q, r", 0, positive=True),
        _P(f"{prefix}stall_angle", "rad", "stall angle (limit for checks and constraints)", 0),
        _P(f"{prefix}max_sideslip", "rad", "maximum sideslip (limit for checks and constraints)", 0),
    )


def environment_specs() -> tuple[ParameterSpec, ...]:
    """Gravity, air density and LAKSA's wind law (``environment.*``)."""
    return (
        _P("environment.gravity", "m/s^2", "gravitational acceleration g", 0, positive=True),
        _P("environment.air_density", "kg/m^3", "air density rho", 0),
        _P("environment.wind_speed", "m/s", "wind speed V_w (at the reference height)", 0),
        _P("environment.shear_exponent", "-", "wind shear exponent (shear_gust wind)", 0, 1),
        _P("environment.reference_height", "m", "wind reference height H_0", 0, positive=True),
        _P("environment.gust_amplitude", "-", "relative gust amplitude", 0, 1),
        _P("environment.gust_frequency", "rad/s", "gust angular frequency", 0),
    )


def inertia_tensor(Ix: ca.SX, Iy: ca.SX, Iz: ca.SX, Ixz: ca.SX) -> ca.SX:
    """LAKSA's inertia tensor ``[[Ix, 0, Ixz], [0, Iy, 0], [Ixz, 0, Iz]]``."""
    return ca.vertcat(ca.horzcat(Ix, 0, Ixz), ca.horzcat(0, Iy, 0), ca.horzcat(Ixz, 0, Iz))


def environment_groups(p: Mapping[str, ca.SX], length: ca.SX) -> dict[str, ca.SX]:
    """Dimensionless wind speed ``vw``, reference height ``h0`` and gust frequency
    ``Omega_w`` for the length scale ``length``."""
    g = p["environment.gravity"]
    return {
        "vw": p["environment.wind_speed"] / ca.sqrt(g * length),
        "h0": p["environment.reference_height"] / length,
        "Omega_w": p["environment.gust_frequency"] * ca.sqrt(length / g),
    }


def kite_groups(p: Mapping[str, ca.SX], length: ca.SX, prefix: str = "kite.") -> dict[str, ca.SX]:
    """LAKSA's groups of a kite: ``mu = rho S L/(2 m)``, ``c = c/L``, ``b = b/L`` and the
    inertia tensor ``iota`` over ``m L**2``."""
    m = p[f"{prefix}mass"]
    s = m * length**2
    return {
        "mu": p["environment.air_density"] * p[f"{prefix}area"] * length / (2 * m),
        "c": p[f"{prefix}chord"] / length,
        "b": p[f"{prefix}span"] / length,
        "iota": inertia_tensor(
            p[f"{prefix}Ix"] / s, p[f"{prefix}Iy"] / s, p[f"{prefix}Iz"] / s, p[f"{prefix}Ixz"] / s
        ),
    }


def wind_field(
    kind: str, tau: ca.SX, p: Mapping[str, ca.SX], d: Mapping[str, ca.SX], min_altitude: float | None = None
) -> Callable[[ca.SX], ca.SX]:
    """``r -> wind velocity at the point r`` (Earth axes, dimensionless) of LAKSA's wind
    law ``kind`` with the groups ``d`` of :func:`environment_groups`."""

    def at(r: ca.SX) -> ca.SX:
        return wind_velocity(
            kind,
            tau,
            -r[2],
            speed=d["vw"],
            shear_exponent=p["environment.shear_exponent"],
            reference_height=d["h0"],
            gust_amplitude=p["environment.gust_amplitude"],
            gust_frequency=d["Omega_w"],
            min_altitude=min_altitude,
        )

    return at


def kite_aerodynamics(
    table: aero_mod.AeroTable,
    v_air: ca.SX,
    omega: ca.SX,
    groups: Mapping[str, ca.SX],
    *,
    mu: ca.SX | None = None,
    deflections: Mapping[str, ca.SX] | None = None,
    full: bool = False,
    atan2_alpha: bool = False,
) -> aero_mod.AeroResult:
    """LAKSA's stability-derivative aerodynamics (:func:`laksa_ocp.mechanics.aero.aerodynamics`)
    of a kite with the groups ``mu``, ``b``, ``c``, ``vt`` of its model (``mu``: another
    mass-density group, e.g. at the local air density)."""
    return aero_mod.aerodynamics(
        table,
        v_air,
        omega,
        mu=groups["mu"] if mu is None else mu,
        span=groups["b"],
        chord=groups["c"],
        reference_speed=groups["vt"],
        deflections=deflections,
        full=full,
        atan2_alpha=atan2_alpha,
    )


def rigid_kite_energies(v_G: ca.SX, omega: ca.SX, iota: ca.SX, r_G: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Kinetic and gravitational potential energy of a rigid kite (units ``m g L``):
    velocity of G ``v_G`` and body rates ``omega`` in body axes, dimensionless inertia
    tensor ``iota``, position of G ``r_G`` in Earth axes (``z`` down)."""
    kinetic = 0.5 * ca.dot(v_G, v_G) + 0.5 * ca.dot(omega, iota @ omega)
    return kinetic, -r_G[2]


def point_outputs(points: Mapping[str, ca.SX], what: str = "point") -> list[tuple[str, str, str, ca.SX]]:
    """``position_<name>`` outputs of named points (Earth axes), described as ``what``."""
    return [(f"position_{n}", "length", f"{what} {n}, Earth axes", r) for n, r in points.items()]


def line_force_outputs(forces: Mapping[str, ca.SX], line: str = "line") -> list[tuple[str, str, str, ca.SX]]:
    """``force_<point>`` outputs: the force of a ``line`` on the kite at each named point
    (Earth axes)."""
    return [
        (f"force_{n}", "force", f"{line} force on the kite at {n}, Earth axes", F) for n, F in forces.items()
    ]


def line_moment_outputs(moments: Mapping[str, ca.SX]) -> list[tuple[str, str, str, ca.SX]]:
    """``moment_<point>`` outputs: the moment about G of the line force at each named
    point (Earth axes)."""
    return [
        (f"moment_{n}", "moment", f"moment about G of the {n} line force, Earth axes", M)
        for n, M in moments.items()
    ]


def energy_outputs(kinetic: ca.SX, potential: ca.SX) -> list[tuple[str, str, str, ca.SX]]:
    """The ``kinetic_energy`` and ``potential_energy`` outputs of a rigid kite."""
    return [
        ("kinetic_energy", "energy", "kinetic energy T", kinetic),
        ("potential_energy", "energy", "gravitational potential energy U", potential),
    ]


@dataclass(frozen=True)
class LinePair:
    """Two inextensible lines from the kite points ``+`` and ``-`` to a common point:
    tensions (``< 0``: compression), forces on the kite and their moments about G (Earth
    axes), line lengths."""

    tension_plus: ca.SX
    tension_minus: ca.SX
    force_plus: ca.SX
    force_minus: ca.SX
    moment_plus: ca.SX
    moment_minus: ca.SX
    length_plus: ca.SX
    length_minus: ca.SX


def line_pair(
    r_plus: ca.SX, r_minus: ca.SX, r_G: ca.SX, load: ca.SX, anchor: ca.SX | None = None
) -> LinePair:
    """The :class:`LinePair` of lines from ``r_plus``, ``r_minus`` to ``anchor`` (default
    the origin) balancing ``load`` (Newton's law: mass times acceleration minus the other
    forces, see :func:`~laksa_ocp.mechanics.tether.two_line_tensions`)."""
    to_p = -r_plus if anchor is None else anchor - r_plus
    to_m = -r_minus if anchor is None else anchor - r_minus
    len_p, len_m = ca.norm_2(to_p), ca.norm_2(to_m)
    u_p, u_m = to_p / len_p, to_m / len_m
    lam_p, lam_m = two_line_tensions(u_p, u_m, load)
    F_p, F_m = lam_p * u_p, lam_m * u_m
    return LinePair(
        lam_p, lam_m, F_p, F_m, ca.cross(r_plus - r_G, F_p), ca.cross(r_minus - r_G, F_m), len_p, len_m
    )


def rigid_kite_outputs(
    origin: str,
    r_G: ca.SX,
    v_G_E: ca.SX,
    a_G_E: ca.SX,
    R_BE: ca.SX,
    omega: ca.SX,
    omega_dot: ca.SX,
    aero,
    wind: ca.SX,
) -> list[tuple[str, str, str, ca.SX]]:
    """The outputs of a rigid kite whose body rates ``omega`` are in body axes: position,
    velocity and acceleration of G from ``origin``, altitude, attitude, angular velocity
    and acceleration, flow angles, airspeed, wind, aerodynamic force and moment."""
    RT = R_BE.T
    return [
        ("position_G", "length", f"kite centre of mass, Earth axes from {origin}", r_G),
        ("velocity_G", "velocity", "velocity of G, Earth axes", v_G_E),
        ("acceleration_G", "acceleration", "acceleration of G, Earth axes", a_G_E),
        ("altitude", "length", f"altitude of G above {origin}", -r_G[2]),
        ("euler_angles", "angle", "yaw, pitch, roll (3-2-1) of the body", euler_321(R_BE)),
        ("angular_velocity", "angular_velocity", "kite angular velocity, Earth axes", RT @ omega),
        ("angular_velocity_body", "angular_velocity", "kite angular velocity (p, q, r), body axes", omega),
        (
            "angular_acceleration",
            "angular_acceleration",
            "kite angular acceleration, Earth axes",
            RT @ omega_dot,
        ),
        ("alpha", "angle", "angle of attack", aero.alpha),
        ("beta", "angle", "sideslip angle", aero.beta),
        ("airspeed", "velocity", "airspeed |v_A|", ca.sqrt(aero.airspeed_squared)),
        ("wind_velocity", "velocity", "wind at G, Earth axes", wind),
        ("aero_force", "force", "aerodynamic force, Earth axes", RT @ aero.force),
        ("aero_moment", "moment", "aerodynamic moment about G, Earth axes", RT @ aero.moment),
    ]


def drawing_outputs(
    r_G: ca.SX, R_BE: ca.SX, d: Mapping[str, ca.SX], p: Mapping[str, ca.SX], length: ca.SX
) -> list[tuple]:
    """The attitude matrix and the wing outline of a rigid kite, for pictures: span
    ``d["b"]`` and chord ``d["c"]`` (dimensionless), arch sizes ``kite.height`` and
    ``kite.tip_height`` over the length scale ``length``."""
    return [
        ("rotation_BE", "dimensionless", "R_BE, row-major (body <- Earth)", ca.vec(R_BE.T)),
        wing_outline_output(
            r_G, R_BE, d["b"], d["c"], p["kite.height"] / length, p["kite.tip_height"] / length
        ),
    ]


def newton_euler_error(
    a_G_E: ca.SX, force_E: ca.SX, iota: ca.SX, omega: ca.SX, omega_dot: ca.SX, moment_B: ca.SX
) -> ca.SX:
    """Largest residual of Newton's and Euler's laws of the kite (LAKSA ``Error0``):
    ``a_G = force`` (Earth axes, gravity included) and ``iota omega' + omega x iota omega
    = moment`` (body axes)."""
    err_force = ca.mmax(ca.fabs(a_G_E - force_E))
    err_moment = ca.mmax(ca.fabs(iota @ omega_dot + ca.cross(omega, iota @ omega) - moment_B))
    return ca.fmax(err_force, err_moment)
