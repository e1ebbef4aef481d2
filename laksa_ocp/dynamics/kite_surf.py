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

from ..mechanics import aero as aero_mod
from ..mechanics.drawing import wing_outline_output
from ..mechanics.lagrange import generalized_forces, lagrange_equations
from ..mechanics.rotations import body_angular_velocity, euler_321, rot_x, rot_y, rot_z, unit_vectors
from ..mechanics.tether import SLACK_RULES, spring_damper_tension
from ..mechanics.wind import WIND_TYPES, wind_velocity
from ..model import Model, Variable
from ..parameters import ParameterSpec
from .common_parameters import rigid_kite_specs, stability_derivative_specs

CITATION = (
    "G. Sanchez-Arriaga, A. Pastor-Rodriguez, R. Borobia-Moreno, R. Schmehl, "
    "A constraint-free flight simulator package for airborne wind energy systems, "
    "J. Phys.: Conf. Ser. 1037 (2018) 062018, doi:10.1088/1742-6596/1037/6/062018"
)

INF = math.inf
_P = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    *rigid_kite_specs("kite.", "kite mass m_k"),
    *stability_derivative_specs("aero."),
    _P("aero.Cydelta_r", "-", "dCY/ddelta_r"),
    _P("aero.Cmdelta_e", "-", "dCm/ddelta_e"),
    _P("aero.Cldelta_a", "-", "dCl/ddelta_a"),
    _P("aero.Cldelta_r", "-", "dCl/ddelta_r"),
    _P("aero.Cndelta_t", "-", "dCn per unit (m_k g) of trailing-line tension difference"),
    _P("aero.reference_speed", "m/s", "reference speed V_T scaling p, q, r", 0, positive=True),
    _P("aero.stall_angle", "rad", "stall angle (limit for constraints; unused by LAKSA)", 0),
    _P("aero.max_sideslip", "rad", "maximum sideslip (limit for constraints)", 0),
    _P("environment.gravity", "m/s^2", "gravitational acceleration g", 0, positive=True),
    _P("environment.air_density", "kg/m^3", "air density rho", 0),
    _P("environment.wind_speed", "m/s", "wind speed V_w (at the reference height)", 0),
    _P("environment.shear_exponent", "-", "wind shear exponent (shear_gust wind)", 0, 1),
    _P("environment.reference_height", "m", "wind reference height H_0", 0, positive=True),
    _P("environment.gust_amplitude", "-", "relative gust amplitude", 0, 1),
    _P("environment.gust_frequency", "rad/s", "gust angular frequency", 0),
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

    wind: str = "uniform"
    aero_full: bool = False
    damping_scale: str = "laksa"
    slack_rule: str = "laksa"
    atan2_alpha: bool = False
    laksa_cy_slot: bool = True

    def __post_init__(self) -> None:
        if self.wind not in WIND_TYPES:
            raise ValueError(f"wind must be one of {WIND_TYPES}, got {self.wind!r}")
        if self.damping_scale not in ("laksa", "paper"):
            raise ValueError("damping_scale must be 'laksa' or 'paper'")
        if self.slack_rule not in SLACK_RULES:
            raise ValueError(f"slack_rule must be one of {SLACK_RULES}")


def dimensionless_groups(p: dict[str, ca.SX], options: KiteSurfOptions) -> dict[str, ca.SX]:
    """LAKSA's dimensionless parameters (``Fun_PND_KS``) from the SI ones."""
    g = p["environment.gravity"]
    m = p["kite.mass"]
    L = p["lines.leading_length"]
    Lt = p["lines.trailing_length"]
    d: dict[str, ca.SX] = {}
    d["mu"] = p["environment.air_density"] * p["kite.area"] * L / (2 * m)
    d["c"] = p["kite.chord"] / L
    d["b"] = p["kite.span"] / L
    s = m * L**2
    d["iota"] = ca.vertcat(
        ca.horzcat(p["kite.Ix"] / s, 0, p["kite.Ixz"] / s),
        ca.horzcat(0, p["kite.Iy"] / s, 0),
        ca.horzcat(p["kite.Ixz"] / s, 0, p["kite.Iz"] / s),
    )
    v_ref = ca.sqrt(g * L)
    d["vt"] = p["aero.reference_speed"] / v_ref
    d["vw"] = p["environment.wind_speed"] / v_ref
    d["h0"] = p["environment.reference_height"] / L
    d["Omega_w"] = p["environment.gust_frequency"] * ca.sqrt(L / g)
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
    cy_slot = "delta_e" if options.laksa_cy_slot else "delta_r"
    return aero_mod.table_from_derivatives(
        {
            ("CX", "bias", 0): p["aero.Cx0"],
            ("CX", "bias", 1): p["aero.Cxalpha"],
            ("CY", "beta", 0): p["aero.Cybeta"],
            ("CY", cy_slot, 0): p["aero.Cydelta_r"],
            ("CZ", "bias", 0): p["aero.Cz0"],
            ("CZ", "bias", 1): p["aero.Czalpha"],
            ("Cl", "beta", 0): p["aero.Clbeta"],
            ("Cl", "p", 0): p["aero.Clp"],
            ("Cl", "delta_a", 0): p["aero.Cldelta_a"],
            ("Cl", "delta_r", 0): p["aero.Cldelta_r"],
            ("Cm", "bias", 0): p["aero.Cm0"],
            ("Cm", "bias", 1): p["aero.Cmalpha"],
            ("Cm", "q", 0): p["aero.Cmq"],
            ("Cm", "delta_e", 0): p["aero.Cmdelta_e"],
            ("Cn", "beta", 0): p["aero.Cnbeta"],
            ("Cn", "r", 0): p["aero.Cnr"],
            ("Cn", "delta_r", 0): p["aero.Cndelta_t"],
        }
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


def kite_surf(options: KiteSurfOptions | None = None, **kwargs) -> Model:
    """Build the KiteSurf model.

    Parameters
    ----------
    options
        Build options; keyword arguments override its fields.

    Returns
    -------
    Model
        States ``(varphi, gamma, eta, theta, chi)`` and rates in LAKSA's order,
        controls ``(power_ratio, bar_angle, power_ratio_rate, bar_angle_rate)``.
    """
    if options is None:
        options = KiteSurfOptions(**kwargs)
    elif kwargs:
        options = KiteSurfOptions(**{**asdict(options), **kwargs})

    t = ca.SX.sym("tau")
    y = ca.SX.sym("y", 10)
    u = ca.SX.sym("u", 4)
    pvec = ca.SX.sym("p", len(PARAMETERS))
    p = {s.name: pvec[i] for i, s in enumerate(PARAMETERS)}
    d = dimensionless_groups(p, options)
    q, qd = y[:5], y[5:]
    varphi, gamma, eta, theta, chi = (q[i] for i in range(5))
    up, nu, up_dot, nu_dot = (u[i] for i in range(4))

    # --- kinematics ------------------------------------------------------------------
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
    r_Ap = body_point(d["xa"], d["ya"], d["za"])
    r_Am = body_point(d["xa"], -d["ya"], d["za"])
    r_Bp = body_point(d["xb"], d["yb"], d["zb"])
    r_Bm = body_point(d["xb"], -d["yb"], d["zb"])
    dist = d["lds"] + up * (d["ls"] - d["lds"] - d["lps"])
    r_C0 = r_OE + dist * k3
    bar_dir = ca.cos(nu) * j3 + ca.sin(nu) * k3
    r_Cp = r_C0 + d["lcb"] / 2 * bar_dir
    r_Cm = r_C0 - d["lcb"] / 2 * bar_dir

    v_G_E = ca.jtimes(r_G, q, qd)
    v_G = RBE @ v_G_E
    omega = body_angular_velocity(RBE, q, qd)

    # --- energies --------------------------------------------------------------------
    iota = d["iota"]
    T_kin = 0.5 * ca.dot(v_G, v_G) + 0.5 * ca.dot(omega, iota @ omega)
    U_pot = -r_G[2]

    # --- elastic trailing lines (forces applied at B+-, bar prescribed) ---------------
    z_all = ca.vertcat(q, up, nu)
    zd_all = ca.vertcat(qd, up_dot, nu_dot)

    def trailing_line(r_B, r_C):
        rho = r_B - r_C
        length = ca.norm_2(rho)
        eps = d["zeta"] * length - 1
        eps_dot = ca.jtimes(eps, z_all, zd_all)
        tension = spring_damper_tension(eps, eps_dot, d["kappa"], d["ft"], rule=options.slack_rule)
        return eps, tension, -tension * rho / length

    eps_p, T_p, f_p_E = trailing_line(r_Bp, r_Cp)
    eps_m, T_m, f_m_E = trailing_line(r_Bm, r_Cm)
    f_p = RBE @ f_p_E
    f_m = RBE @ f_m_E
    arm_p = ca.vertcat(d["xb"], d["yb"], d["zb"])
    arm_m = ca.vertcat(d["xb"], -d["yb"], d["zb"])
    m_p = ca.cross(arm_p, f_p)
    m_m = ca.cross(arm_m, f_m)

    # --- aerodynamics ----------------------------------------------------------------
    vw_E = wind_velocity(
        options.wind,
        t,
        -r_G[2],
        speed=d["vw"],
        shear_exponent=p["environment.shear_exponent"],
        reference_height=d["h0"],
        gust_amplitude=p["environment.gust_amplitude"],
        gust_frequency=d["Omega_w"],
    )
    v_air = v_G - RBE @ vw_E
    delta_t = ca.fabs(T_p) - ca.fabs(T_m)
    aero = aero_mod.aerodynamics(
        _aero_table(p, options),
        v_air,
        omega,
        mu=d["mu"],
        span=d["b"],
        chord=d["c"],
        reference_speed=d["vt"],
        deflections={"delta_r": delta_t},
        full=options.aero_full,
        atan2_alpha=options.atan2_alpha,
    )

    # --- equations of motion ---------------------------------------------------------
    f_total = aero.force + f_p + f_m
    m_total = aero.moment + m_p + m_m
    Q = generalized_forces(qd, forces=[(f_total, v_G)], moments=[(m_total, omega)])
    eom = lagrange_equations(T_kin, U_pot, q, qd, Q)
    ydot = ca.vertcat(qd, eom.accelerations())
    # post-processing takes the accelerations as an input: the explicit model feeds the
    # solved ones, collocation the derivative of its polynomial
    ydot_in = ca.SX.sym("ydot", 10)
    qdd = ydot_in[5:]

    # --- post-processing -------------------------------------------------------------
    a_G_E = ca.jtimes(v_G_E, q, qd) + ca.jtimes(v_G_E, qd, qdd)
    omega_dot = ca.jtimes(omega, q, qd) + ca.jtimes(omega, qd, qdd)
    omega_E = RBE.T @ omega
    omega_dot_E = RBE.T @ omega_dot
    F_A_E = RBE.T @ aero.force
    M_A_E = RBE.T @ aero.moment
    M_p_E = RBE.T @ m_p
    M_m_E = RBE.T @ m_m
    W = ca.vertcat(0, 0, 1)
    uAp = (r_OE - r_Ap) / ca.norm_2(r_OE - r_Ap)
    uAm = (r_OE - r_Am) / ca.norm_2(r_OE - r_Am)
    b = a_G_E - F_A_E - f_p_E - f_m_E - W
    c = ca.dot(uAp, uAm)
    bp, bm = ca.dot(uAp, b), ca.dot(uAm, b)
    lam_p = (bp - c * bm) / (1 - c**2)
    lam_m = (bm - c * bp) / (1 - c**2)
    F_Ap = lam_p * uAp
    F_Am = lam_m * uAm
    M_Ap = ca.cross(r_Ap - r_G, F_Ap)
    M_Am = ca.cross(r_Am - r_G, F_Am)
    short_line = ca.dot(k3, F_Ap + F_Am)
    err_force = ca.mmax(ca.fabs(a_G_E - (W + F_A_E + F_Ap + F_Am + f_p_E + f_m_E)))
    moments_B = aero.moment + m_p + m_m + RBE @ (M_Ap + M_Am)
    err_moment = ca.mmax(ca.fabs(iota @ omega_dot + ca.cross(omega, iota @ omega) - moments_B))
    newton_euler_error = ca.fmax(err_force, err_moment)

    V = ca.sqrt(aero.airspeed_squared)
    outputs: list[tuple[Variable, ca.SX]] = [
        (Variable("position_G", "length", "kite centre of mass, Earth axes from the anchor", 3), r_G),
        (Variable("velocity_G", "velocity", "velocity of G, Earth axes", 3), v_G_E),
        (Variable("acceleration_G", "acceleration", "acceleration of G, Earth axes", 3), a_G_E),
        (Variable("altitude", "length", "altitude of G above the anchor"), -r_G[2]),
        (Variable("euler_angles", "angle", "yaw, pitch, roll (3-2-1) of the body", 3), euler_321(RBE)),
        (Variable("angular_velocity", "angular_velocity", "kite angular velocity, Earth axes", 3), omega_E),
        (
            Variable(
                "angular_velocity_body", "angular_velocity", "kite angular velocity (p, q, r), body axes", 3
            ),
            omega,
        ),
        (
            Variable(
                "angular_acceleration", "angular_acceleration", "kite angular acceleration, Earth axes", 3
            ),
            omega_dot_E,
        ),
        (Variable("alpha", "angle", "angle of attack"), aero.alpha),
        (Variable("beta", "angle", "sideslip angle"), aero.beta),
        (Variable("airspeed", "velocity", "airspeed |v_A|"), V),
        (Variable("wind_velocity", "velocity", "wind at G, Earth axes", 3), vw_E),
        (Variable("aero_force", "force", "aerodynamic force, Earth axes", 3), F_A_E),
        (Variable("aero_moment", "moment", "aerodynamic moment about G, Earth axes", 3), M_A_E),
        (Variable("tension_A+", "force", "tension of the leading line at A+ (Newton's law)"), lam_p),
        (Variable("tension_A-", "force", "tension of the leading line at A-"), lam_m),
        (Variable("tension_B+", "force", "tension of the elastic trailing line at B+"), T_p),
        (Variable("tension_B-", "force", "tension of the elastic trailing line at B-"), T_m),
        (Variable("tension_short_line", "force", "tension of the short line"), short_line),
        (
            Variable(
                "line_pull", "force", "force of all four lines on the pilot, Earth axes (towards the kite)", 3
            ),
            -(F_Ap + F_Am + f_p_E + f_m_E),
        ),
        (Variable("force_A+", "force", "leading-line force on the kite at A+, Earth axes", 3), F_Ap),
        (Variable("force_A-", "force", "leading-line force on the kite at A-, Earth axes", 3), F_Am),
        (Variable("force_B+", "force", "trailing-line force on the kite at B+, Earth axes", 3), f_p_E),
        (Variable("force_B-", "force", "trailing-line force on the kite at B-, Earth axes", 3), f_m_E),
        (Variable("moment_A+", "moment", "moment about G of the A+ line force, Earth axes", 3), M_Ap),
        (Variable("moment_A-", "moment", "moment about G of the A- line force, Earth axes", 3), M_Am),
        (Variable("moment_B+", "moment", "moment about G of the B+ line force, Earth axes", 3), M_p_E),
        (Variable("moment_B-", "moment", "moment about G of the B- line force, Earth axes", 3), M_m_E),
        (Variable("elongation_B+", "dimensionless", "relative elongation of the B+ line"), eps_p),
        (Variable("elongation_B-", "dimensionless", "relative elongation of the B- line"), eps_m),
        (Variable("power_ratio", "dimensionless", "power ratio u_p"), up),
        (Variable("bar_angle", "angle", "bar angle nu"), nu),
        (Variable("position_knot", "length", "knot O_E, Earth axes", 3), r_OE),
        (Variable("position_A+", "length", "point A+, Earth axes", 3), r_Ap),
        (Variable("position_A-", "length", "point A-, Earth axes", 3), r_Am),
        (Variable("position_B+", "length", "point B+, Earth axes", 3), r_Bp),
        (Variable("position_B-", "length", "point B-, Earth axes", 3), r_Bm),
        (Variable("position_C+", "length", "bar end C+, Earth axes", 3), r_Cp),
        (Variable("position_C-", "length", "bar end C-, Earth axes", 3), r_Cm),
        (Variable("rotation_BE", "dimensionless", "R_BE, row-major (body <- Earth)", 9), ca.vec(RBE.T)),
        wing_outline_output(
            r_G,
            RBE,
            d["b"],
            d["c"],
            p["kite.height"] / p["lines.leading_length"],
            p["kite.tip_height"] / p["lines.leading_length"],
        ),
        (Variable("kinetic_energy", "energy", "kinetic energy"), T_kin),
        (Variable("potential_energy", "energy", "gravitational potential energy"), U_pot),
        (
            Variable("newton_euler_error", "dimensionless", "max Newton-Euler residual (LAKSA Error0)"),
            newton_euler_error,
        ),
    ]

    args = [t, y, u, pvec]
    names_in = ["tau", "y", "u", "p"]
    ode = ca.Function("kite_surf_ode", args, [ydot], names_in, ["ydot"])
    E = ca.diagcat(ca.SX.eye(5), eom.M)
    implicit = ca.Function("kite_surf_implicit", args, [E, ca.vertcat(qd, eom.F)], names_in, ["E", "f"])
    out_names = [v.name for v, _ in outputs]
    output_function_implicit = ca.Function(
        "kite_surf_outputs_implicit",
        [*args, ydot_in],
        [e for _, e in outputs],
        [*names_in, "ydot"],
        out_names,
    )
    output_function = ca.Function(
        "kite_surf_outputs", args, output_function_implicit(*args, ydot), names_in, out_names
    )
    energy = ca.Function("kite_surf_energy", args, [T_kin, U_pot], names_in, ["kinetic", "potential"])
    L = p["lines.leading_length"]
    g = p["environment.gravity"]
    scales = ca.Function(
        "kite_surf_scales",
        [pvec],
        [L, ca.sqrt(L / g), p["kite.mass"] * g],
        ["p"],
        ["length", "time", "force"],
    )
    return Model(
        name="kite_surf",
        states=_STATES,
        controls=_CONTROLS,
        parameters=PARAMETERS,
        outputs=tuple(v for v, _ in outputs),
        ode=ode,
        implicit=implicit,
        output_function=output_function,
        scales=scales,
        energy=energy,
        output_function_implicit=output_function_implicit,
        n_coordinates=5,
        nominal_controls={"power_ratio": 0.5, "bar_angle": 0.0},
        trim_guess=(0.0, math.pi / 4, 0.0, -math.pi / 6, 0.0, 0, 0, 0, 0, 0),
        options=asdict(options),
        citation=CITATION,
    )
