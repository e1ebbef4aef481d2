"""KiteSurf: a rigid kite on four lines with a control bar (LAKSA's KiteSurf module).

Two inelastic leading-edge lines run from the kite points ``A+-`` to a massless knot
``O_E``; a short line joins the knot to the ground anchor through the centre of a control
bar; two elastic trailing-edge lines run from ``B+-`` to the bar ends ``C+-``. The bar
position is prescribed by the power ratio ``u_p`` and the bar angle ``nu``. Five
generalised coordinates ``(varphi, gamma, eta, theta, chi)``.

Only the kinematics, the energies and the applied forces are written here; the
equations of motion come from :mod:`laksa_ocp.mechanics.lagrange` by AD.

Reference: G. Sanchez-Arriaga, A. Pastor-Rodriguez, R. Borobia-Moreno, R. Schmehl,
"A constraint-free flight simulator package for airborne wind energy systems",
J. Phys.: Conf. Ser. 1037 (2018) 062018, doi:10.1088/1742-6596/1037/6/062018.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca

from ..docstrings import fill
from ..mechanics import aero as aero_mod
from ..mechanics.lagrange import generalized_forces, lagrange_equations
from ..mechanics.rotations import body_angular_velocity, rot_x, rot_y, rot_z, unit_vectors
from ..mechanics.tether import SLACK_RULES, spring_damper_tension
from ..mechanics.wind import WIND_TYPES
from ..model import Model, Variable
from ..model_builder import ModelBuilder, build_options, gravity_scales
from ..options import check, option
from ..parameters import ParameterSpec
from . import rigid_kite as rk

CITATION = (
    "G. Sanchez-Arriaga, A. Pastor-Rodriguez, R. Borobia-Moreno, R. Schmehl, "
    "A constraint-free flight simulator package for airborne wind energy systems, "
    "J. Phys.: Conf. Ser. 1037 (2018) 062018, doi:10.1088/1742-6596/1037/6/062018"
)

_P = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    *rk.rigid_kite_specs("kite.", "kite mass m_k"),
    *rk.stability_derivative_specs("aero."),
    *rk.control_derivative_specs("aero."),
    _P("aero.Cndelta_t", "-", "dCn per unit (m_k g) of trailing-line tension difference"),
    *rk.flight_limit_specs("aero."),
    *rk.environment_specs(),
    _P("lines.leading_length", "m", "leading-line length L_l (line plus bridle)", 0, positive=True),
    _P("lines.trailing_length", "m", "natural length L_t of the trailing lines", 0, positive=True),
    _P("lines.young_modulus", "Pa", "Young modulus E_t of the trailing lines", 0, positive=True),
    _P("lines.trailing_diameter", "m", "diameter d_t of the trailing lines", 0, positive=True),
    _P("lines.damping_time", "s", "damping time F_t of the trailing lines", 0),
    _P("lines.XA", "m", "x_B of attachment A+"),
    _P("lines.YA", "m", "y_B of attachment A+", 0, positive=True),
    _P("lines.ZA", "m", "z_B of attachment A+"),
    _P("lines.XB", "m", "x_B of attachment B+"),
    _P("lines.YB", "m", "y_B of attachment B+", 0, positive=True),
    _P("lines.ZB", "m", "z_B of attachment B+"),
    _P("bar.length", "m", "control bar length L_CB", 0, positive=True),
    _P("bar.short_line_length", "m", "short line length L_s", 0, positive=True),
    _P("bar.depower_stopper", "m", "depower ball distance L_ds from the knot", 0),
    _P("bar.power_stopper", "m", "power ball distance L_ps from the anchor", 0),
)

STATE_NAMES = ("varphi", "gamma", "eta", "theta", "chi")


@dataclass(frozen=True)
class KiteSurfOptions:
    """Build options of :func:`kite_surf`.

    Attributes
    ----------
    wind
        ``"uniform"`` (LAKSA wind type 0) or ``"shear_gust"`` (type 1).
    aero_full
        Normalise body rates with the airspeed (LAKSA ``Full = 1``).
    damping_scale
        ``"laksa"``: dimensionless damping ``f_t = F_t sqrt(g/L_t)`` as LAKSA's code;
        ``"paper"``: ``F_t sqrt(g/L_l)`` as the paper (dimensionally consistent).
    slack_rule
        Trailing-line tension rule, see :mod:`laksa_ocp.mechanics.tether`.
    atan2_alpha
        Use ``atan2`` for the angle of attack instead of LAKSA's ``atan``.
    laksa_cy_slot
        Put ``Cydelta_r`` in the ``delta_e`` slot of the CY row as LAKSA does (where it
        has no effect); ``False`` puts it in the ``delta_r`` slot.
    """

    wind: str = option("uniform", choices=WIND_TYPES)
    aero_full: bool = False
    damping_scale: str = option("laksa", choices=("laksa", "paper"))
    slack_rule: str = option("laksa", choices=SLACK_RULES)
    atan2_alpha: bool = False
    laksa_cy_slot: bool = True

    def __post_init__(self) -> None:
        check(self)


def dimensionless_groups(p: dict[str, ca.SX], options: KiteSurfOptions) -> dict[str, ca.SX]:
    """LAKSA's dimensionless parameters (``Fun_PND_KS``) from the SI ones."""
    g = p["environment.gravity"]
    m = p["kite.mass"]
    L = p["lines.leading_length"]
    Lt = p["lines.trailing_length"]
    d: dict[str, ca.SX] = {**rk.kite_groups(p, L), **rk.environment_groups(p, L)}
    d["vt"] = p["aero.reference_speed"] / ca.sqrt(g * L)
    for k in ("XA", "YA", "ZA", "XB", "YB", "ZB"):
        d[k.lower()] = p[f"lines.{k}"] / L
    d["l"] = ca.sqrt(1 - d["ya"] ** 2)
    d["zeta"] = L / Lt
    d["kappa"] = p["lines.young_modulus"] * math.pi * p["lines.trailing_diameter"] ** 2 / 4 / (m * g)
    scale_len = Lt if options.damping_scale == "laksa" else L
    d["ft"] = p["lines.damping_time"] * ca.sqrt(g / scale_len)
    d["lcb"] = p["bar.length"] / L
    d["ls"] = p["bar.short_line_length"] / L
    d["lds"] = p["bar.depower_stopper"] / L
    d["lps"] = p["bar.power_stopper"] / L
    return d


def _aero_table(p: dict[str, ca.SX], options: KiteSurfOptions) -> aero_mod.AeroTable:
    # the trailing-line tension difference steers like a rudder: Cndelta_t in its slot
    names = ("Cx0", "Cxalpha", "Cybeta", "Cydelta_r", "Cz0", "Czalpha", "Clbeta", "Clp", "Cldelta_a")
    names += ("Cldelta_r", "Cm0", "Cmalpha", "Cmq", "Cmdelta_e", "Cnbeta", "Cnr")
    return aero_mod.laksa_table(
        {**{n: p[f"aero.{n}"] for n in names}, "Cndelta_r": p["aero.Cndelta_t"]},
        cy_rudder_in_elevator_slot=options.laksa_cy_slot,
    )


_STATES = tuple(
    [Variable(n, "angle", f"generalised coordinate {n}") for n in STATE_NAMES]
    + [Variable(f"{n}_dot", "angular_velocity", f"rate of {n}") for n in STATE_NAMES]
)

_CONTROLS = (
    Variable("power_ratio", "dimensionless", "power ratio u_p in [0, 1]"),
    Variable("bar_angle", "angle", "bar rotation angle nu in the line plane"),
    Variable("power_ratio_rate", "rate", "d u_p / dt", derivative_of="power_ratio"),
    Variable("bar_angle_rate", "angular_velocity", "d nu / dt", derivative_of="bar_angle"),
)


def _geometry(q: ca.SX, up: ca.SX, nu: ca.SX, d: dict[str, ca.SX]) -> dict[str, ca.SX]:
    """Frames and points of the kite, the knot and the bar (Earth axes, from the anchor)."""
    varphi, gamma, eta, theta, chi = (q[i] for i in range(5))
    R1E = rot_y(gamma) @ rot_z(varphi)
    R2E = rot_x(eta) @ R1E
    R3E = rot_x(chi) @ R2E
    RBE = rot_y(theta) @ R2E
    _, j2, k2 = unit_vectors(R2E)
    _, j3, k3 = unit_vectors(R3E)
    iB, jB, kB = unit_vectors(RBE)
    r_OE = -d["ls"] * k3
    r_O2 = r_OE - d["l"] * k2
    r_G = r_O2 - (d["xa"] * iB + d["za"] * kB)
    body_point = lambda x_, y_, z_: r_G + x_ * iB + y_ * jB + z_ * kB  # noqa: E731
    dist = d["lds"] + up * (d["ls"] - d["lds"] - d["lps"])
    r_C0 = r_OE + dist * k3
    bar_dir = ca.cos(nu) * j3 + ca.sin(nu) * k3
    return {
        "RBE": RBE,
        "k3": k3,
        "O_E": r_OE,
        "r_G": r_G,
        "A+": body_point(d["xa"], d["ya"], d["za"]),
        "A-": body_point(d["xa"], -d["ya"], d["za"]),
        "B+": body_point(d["xb"], d["yb"], d["zb"]),
        "B-": body_point(d["xb"], -d["yb"], d["zb"]),
        "C+": r_C0 + d["lcb"] / 2 * bar_dir,
        "C-": r_C0 - d["lcb"] / 2 * bar_dir,
    }


def _trailing_line(r_B: ca.SX, r_C: ca.SX, z: ca.SX, zd: ca.SX, d: dict, options: KiteSurfOptions) -> tuple:
    """Elongation, tension and force on the kite (Earth axes) of an elastic line B -> C."""
    rho = r_B - r_C
    length = ca.norm_2(rho)
    eps = d["zeta"] * length - 1
    eps_dot = ca.jtimes(eps, z, zd)
    tension = spring_damper_tension(eps, eps_dot, d["kappa"], d["ft"], rule=options.slack_rule)
    return eps, tension, -tension * rho / length


@fill
def kite_surf(options: KiteSurfOptions | None = None, **kwargs) -> Model:
    """Build the KiteSurf model.

    %(factory_parameters)s

    Returns
    -------
    Model
        States ``(varphi, gamma, eta, theta, chi)`` and rates in LAKSA's order,
        controls ``(power_ratio, bar_angle, power_ratio_rate, bar_angle_rate)``.
    """
    options = build_options(KiteSurfOptions, options, kwargs)

    b = ModelBuilder(
        "kite_surf", states=_STATES, controls=_CONTROLS, parameters=PARAMETERS, citation=CITATION
    )
    t, y, u, p = b.t, b.y, b.u, b.p
    d = dimensionless_groups(p, options)
    q, qd = y[:5], y[5:]
    up, nu, up_dot, nu_dot = (u[i] for i in range(4))

    # --- kinematics ------------------------------------------------------------------
    k = _geometry(q, up, nu, d)
    RBE, r_G = k["RBE"], k["r_G"]

    v_G_E = ca.jtimes(r_G, q, qd)
    v_G = RBE @ v_G_E
    omega = body_angular_velocity(RBE, q, qd)

    # --- energies --------------------------------------------------------------------
    iota = d["iota"]
    T_kin, U_pot = rk.rigid_kite_energies(v_G, omega, iota, r_G)

    # --- elastic trailing lines (forces applied at B+-, bar prescribed) ---------------
    z_all, zd_all = ca.vertcat(q, up, nu), ca.vertcat(qd, up_dot, nu_dot)
    eps_p, T_p, f_p_E = _trailing_line(k["B+"], k["C+"], z_all, zd_all, d, options)
    eps_m, T_m, f_m_E = _trailing_line(k["B-"], k["C-"], z_all, zd_all, d, options)
    f_p = RBE @ f_p_E
    f_m = RBE @ f_m_E
    m_p = ca.cross(ca.vertcat(d["xb"], d["yb"], d["zb"]), f_p)
    m_m = ca.cross(ca.vertcat(d["xb"], -d["yb"], d["zb"]), f_m)

    # --- aerodynamics ----------------------------------------------------------------
    vw_E = rk.wind_field(options.wind, t, p, d)(r_G)
    aero = rk.kite_aerodynamics(
        _aero_table(p, options),
        v_G - RBE @ vw_E,
        omega,
        d,
        deflections={"delta_r": ca.fabs(T_p) - ca.fabs(T_m)},
        full=options.aero_full,
        atan2_alpha=options.atan2_alpha,
    )

    # --- equations of motion ---------------------------------------------------------
    Q = generalized_forces(
        qd, forces=[(aero.force + f_p + f_m, v_G)], moments=[(aero.moment + m_p + m_m, omega)]
    )
    eom = lagrange_equations(T_kin, U_pot, q, qd, Q)

    # --- post-processing: with the accelerations of b.ydot ----------------------------
    qdd = b.ydot[5:]
    a_G_E = ca.jtimes(v_G_E, q, qd) + ca.jtimes(v_G_E, qd, qdd)
    omega_dot = ca.jtimes(omega, q, qd) + ca.jtimes(omega, qd, qdd)
    F_A_E = RBE.T @ aero.force
    W = ca.vertcat(0, 0, 1)
    r_OE, r_Ap, r_Am = k["O_E"], k["A+"], k["A-"]
    lines = rk.line_pair(r_Ap, r_Am, r_G, a_G_E - F_A_E - f_p_E - f_m_E - W, anchor=r_OE)
    lam_p, lam_m, F_Ap, F_Am = lines.tension_plus, lines.tension_minus, lines.force_plus, lines.force_minus
    M_Ap, M_Am = lines.moment_plus, lines.moment_minus
    b.outputs(rk.rigid_kite_outputs("the anchor", r_G, v_G_E, a_G_E, RBE, omega, omega_dot, aero, vw_E))
    b.outputs(
        [
            ("tension_A+", "force", "tension of the leading line at A+ (Newton's law)", lam_p),
            ("tension_A-", "force", "tension of the leading line at A-", lam_m),
            ("tension_B+", "force", "tension of the elastic trailing line at B+", T_p),
            ("tension_B-", "force", "tension of the elastic trailing line at B-", T_m),
            ("tension_short_line", "force", "tension of the short line", ca.dot(k["k3"], F_Ap + F_Am)),
            (
                "line_pull",
                "force",
                "force of all four lines on the pilot, Earth axes (towards the kite)",
                -(F_Ap + F_Am + f_p_E + f_m_E),
            ),
            *rk.line_force_outputs({"A+": F_Ap, "A-": F_Am}, "leading-line"),
            *rk.line_force_outputs({"B+": f_p_E, "B-": f_m_E}, "trailing-line"),
            *rk.line_moment_outputs({"A+": M_Ap, "A-": M_Am, "B+": RBE.T @ m_p, "B-": RBE.T @ m_m}),
            ("elongation_B+", "dimensionless", "relative elongation of the B+ line", eps_p),
            ("elongation_B-", "dimensionless", "relative elongation of the B- line", eps_m),
            ("power_ratio", "dimensionless", "power ratio u_p", up),
            ("bar_angle", "angle", "bar angle nu", nu),
            ("position_knot", "length", "knot O_E, Earth axes", r_OE),
            *rk.point_outputs({n: k[n] for n in ("A+", "A-", "B+", "B-")}),
            *rk.point_outputs({n: k[n] for n in ("C+", "C-")}, "bar end"),
            *rk.drawing_outputs(r_G, RBE, d, p, p["lines.leading_length"]),
            *rk.energy_outputs(T_kin, U_pot),
            (
                "newton_euler_error",
                "dimensionless",
                "max Newton-Euler residual (LAKSA Error0)",
                rk.newton_euler_error(
                    a_G_E,
                    W + F_A_E + F_Ap + F_Am + f_p_E + f_m_E,
                    iota,
                    omega,
                    omega_dot,
                    aero.moment + m_p + m_m + RBE @ (M_Ap + M_Am),
                ),
            ),
        ]
    )
    L, g = p["lines.leading_length"], p["environment.gravity"]
    return b.build(
        ode=ca.vertcat(qd, eom.accelerations()),
        implicit=(ca.diagcat(ca.SX.eye(5), eom.M), ca.vertcat(qd, eom.F)),
        energy=(T_kin, U_pot),
        scales=gravity_scales(L, g, p["kite.mass"]),
        n_coordinates=5,
        nominal_controls={"power_ratio": 0.5, "bar_angle": 0.0},
        trim_guess=(0.0, math.pi / 4, 0.0, -math.pi / 6, 0.0, 0, 0, 0, 0, 0),
        options=asdict(options),
    )
