"""Point-mass kite on a straight elastic tether: the reduced model of quick power estimates.

The kite is a point mass ``m`` with lift and drag; the tether is a straight, massless
spring-damper from the ground anchor to the kite whose natural length is reeled by the
winch. The aerodynamic force uses the apparent wind ``w_a = v_w - v``: drag along it,
lift perpendicular to it in the plane of the apparent wind and the tether, turned about
the apparent wind by the roll angle (steering). The tether's drag is lumped at the kite
as the usual quarter of its cross-flow drag (an added drag coefficient
``C_D,t d l / (4 S)``).

State (dimensionless with the tether's natural length ``L0`` at zero reel-out, the time
``sqrt(L0/g)`` and the force ``m g``)::

    y = [x, y, z, vx, vy, vz]          Earth axes, anchor at the origin, z down

Controls: ``lift_coefficient`` C_L, ``roll_angle`` (steering), ``reel_out`` (natural
length minus ``L0``) and its rate. Earth axes are LAKSA's: ``x`` upwind (the wind blows
along ``-x``).

Reference: M. Diehl, "Airborne wind energy: basic concepts and physical foundations",
in U. Ahrens, M. Diehl, R. Schmehl (eds.), Airborne Wind Energy, Springer (2013) 3-22,
doi:10.1007/978-3-642-39965-7_1.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca
import numpy as np

from ..docstrings import fill
from ..mechanics.periodic_paths import periodic_derivative
from ..mechanics.tether import SLACK_RULES, spring_damper_tension
from ..mechanics.wind import WIND_TYPES
from ..model import Model, Variable
from ..model_builder import ModelBuilder, build_options, gravity_scales
from ..options import check, option
from ..parameters import ParameterSpec
from .rigid_kite import environment_groups, environment_specs, wind_field

CITATION = (
    "M. Diehl, Airborne wind energy: basic concepts and physical foundations, in U. Ahrens, M. Diehl, "
    "R. Schmehl (eds.), Airborne Wind Energy, Springer (2013) 3-22, doi:10.1007/978-3-642-39965-7_1"
)

_P = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("kite.mass", "kg", "kite mass m (with its bridle and control unit)", 0, positive=True),
    _P("kite.area", "m^2", "projected wing area S", 0, positive=True),
    _P("aero.drag_coefficient", "-", "zero-lift drag coefficient C_D0", 0),
    _P("aero.induced_drag_factor", "-", "k of the drag polar C_D = C_D0 + k C_L**2", 0),
    *environment_specs(),
    _P("tether.length", "m", "natural tether length L0 at zero reel-out (length scale)", 0, positive=True),
    _P("tether.diameter", "m", "tether diameter d", 0, positive=True),
    _P("tether.young_modulus", "Pa", "Young modulus E of the tether", 0, positive=True),
    _P("tether.damping_time", "s", "damping time F_t (T = EA (eps + F_t deps/dt))", 0),
    _P("tether.drag_coefficient", "-", "cross-flow drag coefficient C_D,t of the tether", 0),
)

_STATES = (
    *(Variable(a, "length", f"{a}_E of the kite") for a in ("x", "y", "z")),
    *(Variable(f"v{a}", "velocity", f"velocity of the kite along {a}_E") for a in ("x", "y", "z")),
)

_CONTROLS = (
    Variable("lift_coefficient", "dimensionless", "lift coefficient C_L"),
    Variable("roll_angle", "angle", "roll of the lift about the apparent wind (steering)"),
    Variable("reel_out", "length", "natural tether length minus L0"),
    Variable("reel_out_rate", "velocity", "reel-out speed", derivative_of="reel_out"),
)


@dataclass(frozen=True)
class PointMassOptions:
    """Build options of :func:`point_mass`.

    Attributes
    ----------
    wind
        ``"uniform"`` or ``"shear_gust"`` (LAKSA's wind laws, evaluated at the kite).
    slack_rule
        Tether tension rule (:mod:`laksa_ocp.mechanics.tether`); ``"smooth"`` for
        gradient-based optimisation through slack.
    min_altitude
        Floor of the altitude in the ``shear_gust`` wind law (``None``: no floor).
    """

    wind: str = option("uniform", choices=WIND_TYPES)
    slack_rule: str = option("laksa", choices=SLACK_RULES)
    min_altitude: float | None = None

    def __post_init__(self) -> None:
        check(self)


def dimensionless_groups(p: dict[str, ca.SX]) -> dict[str, ca.SX]:
    """``mu = rho S L0/(2 m)``, tether stiffness ``kappa = E A/(m g)``, damping time, the
    tether-drag group ``C_D,t d L0/(4 S)`` and the wind groups."""
    g, m, L0 = p["environment.gravity"], p["kite.mass"], p["tether.length"]
    d = environment_groups(p, L0)
    d["mu"] = p["environment.air_density"] * p["kite.area"] * L0 / (2 * m)
    d["kappa"] = p["tether.young_modulus"] * math.pi * p["tether.diameter"] ** 2 / 4 / (m * g)
    d["ft"] = p["tether.damping_time"] * ca.sqrt(g / L0)
    d["tether_drag"] = p["tether.drag_coefficient"] * p["tether.diameter"] * L0 / (4 * p["kite.area"])
    return d


@fill
def point_mass(options: PointMassOptions | None = None, **kwargs) -> Model:
    """Build the point-mass kite model.

    %(factory_parameters)s

    Returns
    -------
    Model
        States ``(x, y, z, vx, vy, vz)``, controls ``(lift_coefficient, roll_angle,
        reel_out, reel_out_rate)``.
    """
    options = build_options(PointMassOptions, options, kwargs)
    b = ModelBuilder(
        "point_mass", states=_STATES, controls=_CONTROLS, parameters=PARAMETERS, citation=CITATION
    )
    p, r, v = b.p, b.y[:3], b.y[3:]
    c_L, roll, reel, reel_rate = (b.u[i] for i in range(4))
    d = dimensionless_groups(p)

    # --- kinematics: tether direction, natural length and strain ---------------------
    dist = ca.norm_2(r)
    e_r = r / dist  # from the anchor to the kite
    length = 1 + reel
    eps = dist / length - 1
    eps_dot = ca.dot(e_r, v) / length - dist * reel_rate / length**2

    # --- forces (units m g): tether, aerodynamics, gravity -------------------------------
    tension = spring_damper_tension(eps, eps_dot, d["kappa"], d["ft"], rule=options.slack_rule)
    wind = wind_field(options.wind, b.t, p, d, options.min_altitude)(r)
    w_a = wind - v  # apparent wind
    speed = ca.norm_2(w_a)
    e_w = w_a / speed
    lift0 = e_r - ca.dot(e_r, e_w) * e_w  # in the plane of the apparent wind and the tether
    lift0 = lift0 / ca.norm_2(lift0)
    e_L = ca.cos(roll) * lift0 + ca.sin(roll) * ca.cross(e_w, lift0)
    c_D = p["aero.drag_coefficient"] + p["aero.induced_drag_factor"] * c_L**2 + d["tether_drag"] * length
    aero = d["mu"] * speed**2 * (c_L * e_L + c_D * e_w)
    gravity = ca.vertcat(0, 0, 1)
    force = aero + gravity - tension * e_r

    # --- outputs ---------------------------------------------------------------------------
    kinetic = 0.5 * ca.dot(v, v)
    potential = -r[2] + ca.if_else(eps > 0, d["kappa"] * length * eps**2 / 2, 0)
    b.outputs(
        [
            ("position", "length", "kite position, Earth axes from the anchor", r),
            ("velocity", "velocity", "kite velocity, Earth axes", v),
            ("acceleration", "acceleration", "kite acceleration, Earth axes", b.ydot[3:]),
            ("altitude", "length", "altitude of the kite above the anchor", -r[2]),
            ("elevation", "angle", "elevation of the tether above the horizon", ca.asin(-e_r[2])),
            ("azimuth", "angle", "azimuth of the tether from downwind, towards +y", ca.atan2(r[1], -r[0])),
            ("tension_tether", "force", "tether tension", tension),
            ("elongation", "dimensionless", "relative elongation of the tether", eps),
            ("tether_length", "length", "natural tether length", length),
            ("reel_speed", "velocity", "reel-out speed (positive out)", reel_rate),
            ("winch_power", "power", "mechanical winch power tension x reel speed", tension * reel_rate),
            ("airspeed", "velocity", "airspeed |w_a|", speed),
            ("apparent_wind", "velocity", "apparent wind at the kite, Earth axes", w_a),
            ("wind_velocity", "velocity", "wind at the kite, Earth axes", wind),
            ("aero_force", "force", "aerodynamic force, Earth axes", aero),
            ("drag_coefficient", "dimensionless", "total drag coefficient (tether drag included)", c_D),
            ("kinetic_energy", "energy", "kinetic energy", kinetic),
            ("potential_energy", "energy", "gravitational plus elastic potential energy", potential),
        ]
    )
    el, stretched = math.radians(75.0), 1.0007  # a taut tether (the slack switch is at eps = 0)
    return b.build(
        ode=ca.vertcat(v, force),
        implicit=(ca.SX.eye(6), ca.vertcat(v, force)),
        energy=(kinetic, potential),
        scales=gravity_scales(p["tether.length"], p["environment.gravity"], p["kite.mass"]),
        nominal_controls={"lift_coefficient": 0.8, "roll_angle": 0.0, "reel_out": 0.0},
        trim_guess=(-stretched * math.cos(el), 0.0, -stretched * math.sin(el), 0.0, 0.0, 0.0),
        options=asdict(options),
    )


def states_on_path(
    model: Model, p: np.ndarray, positions: np.ndarray, period: float, angle_of_attack: float = 0.0
) -> tuple[np.ndarray, dict[str, int]]:
    """Point-mass states along a closed path sampled at ``k period / M`` (dimensionless
    positions, shape ``(M, 3)``): the positions and their spectral time derivatives.
    ``angle_of_attack`` has no meaning for a point mass and must be 0. No angle winds."""
    if angle_of_attack:
        raise ValueError("a point-mass kite has no attitude: angle_of_attack must be 0")
    r = np.asarray(positions, float)
    v = np.column_stack([periodic_derivative(r[:, j], period) for j in range(3)])
    return np.hstack([r, v]), {}
