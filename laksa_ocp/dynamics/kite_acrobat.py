"""KiteAcrobat: a rigid two-line kite on straight lines of prescribed length (LAKSA's KiteAcrobat).

Two massless, inextensible, straight lines join a fixed ground point ``O_E`` to the kite
points ``A+`` and ``A-`` (placed symmetrically about the kite's symmetry plane). Their
lengths are prescribed functions of time, given through the length ``l`` of the median
``O_E O_2`` of the line triangle (``O_2`` the midpoint of ``A+ A-``) and the angle
``delta`` between that median and the perpendicular to ``A+ A-`` inside the triangle's
plane ``Pi``. With both lengths known the triangle is rigid, so the kite has four degrees
of freedom ``(varphi, gamma, eta, theta)``:

* ``varphi`` (about the vertical ``z_E``) then ``gamma`` (about the new ``y``) orient the
  plane ``Pi`` (frame ``S_1``, ``x_1`` normal to ``Pi``);
* ``eta`` turns the kite-line assembly inside ``Pi`` about ``x_1`` (frame ``S_2``, ``y_2``
  along ``A- -> A+``);
* ``theta`` pitches the kite about ``y_2`` (body frame ``S_B``).

Only the kinematics (position of the centre of mass and the body rotation as functions of
the coordinates and of the controls), the energies and the aerodynamic force and moment
are written here; the equations of motion, including the rheonomic terms of the
time-varying lines, come from :func:`laksa_ocp.mechanics.lagrange.lagrange_equations` by
AD. The line tensions are ideal constraint forces: they do no virtual work and are
recovered afterwards from Newton's law projected on the two line directions.

Variables are LAKSA's dimensionless ones: lengths over the reference line length ``L0``,
time ``tau = t sqrt(g/L0)``, forces over ``m g``.

Reference: G. Sanchez-Arriaga, M. Garcia-Villalba, R. Schmehl, "Modeling and dynamics of a
two-line kite", Applied Mathematical Modelling 47 (2017) 473-486,
doi:10.1016/j.apm.2017.03.030.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca

from ..mechanics import aero as aero_mod
from ..mechanics.drawing import wing_outline_output
from ..mechanics.lagrange import generalized_forces, lagrange_equations, total_derivative
from ..mechanics.rotations import body_angular_velocity, euler_321, rot_x, rot_y, rot_z, unit_vectors
from ..mechanics.wind import WIND_TYPES, wind_velocity
from ..model import Model, Variable
from ..parameters import ParameterSpec
from .common_parameters import rigid_kite_specs, stability_derivative_specs

CITATION = (
    "G. Sanchez-Arriaga, M. Garcia-Villalba, R. Schmehl, Modeling and dynamics of a two-line kite, "
    "Applied Mathematical Modelling 47 (2017) 473-486, doi:10.1016/j.apm.2017.03.030"
)

_P = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    *rigid_kite_specs("kite."),
    *stability_derivative_specs("aero."),
    _P("aero.reference_speed", "m/s", "reference speed V_ref scaling p, q, r", 0, positive=True),
    _P("aero.stall_angle", "rad", "stall angle (limit for checks and constraints)", 0),
    _P("aero.max_sideslip", "rad", "maximum sideslip (limit for constraints; unused by LAKSA)", 0),
    _P("environment.gravity", "m/s^2", "gravitational acceleration g", 0, positive=True),
    _P("environment.air_density", "kg/m^3", "air density rho", 0),
    _P("environment.wind_speed", "m/s", "wind speed V_w (at the reference height)", 0),
    _P("environment.shear_exponent", "-", "wind shear exponent (shear_gust wind)", 0, 1),
    _P("environment.reference_height", "m", "wind reference height H_0", 0, positive=True),
    _P("environment.gust_amplitude", "-", "relative gust amplitude", 0, 1),
    _P("environment.gust_frequency", "rad/s", "gust angular frequency", 0),
    _P("lines.length", "m", "reference line length L0 (length scale)", 0, positive=True),
    _P("lines.XA", "m", "x_B of attachment A+ (ahead of G)"),
    _P("lines.YA", "m", "y_B of attachment A+ (half the distance A+ A-)", 0, positive=True),
    _P("lines.ZA", "m", "z_B of attachment A+ (below G, towards the lines)"),
)

STATE_NAMES = ("varphi", "gamma", "eta", "theta")

#: LAKSA's default L0 = 200 m and Y_A = 2.9 m: median length for equal lines of length L0
DEFAULT_NOMINAL_MEDIAN_LENGTH = math.sqrt(200.0**2 - 2.9**2)


@dataclass(frozen=True)
class KiteAcrobatOptions:
    """Build options of :func:`kite_acrobat`.

    Attributes
    ----------
    wind
        ``"uniform"`` (LAKSA wind type 0) or ``"shear_gust"`` (type 1, evaluated at G).
    aero_full
        Normalise body rates with the instantaneous airspeed (LAKSA ``Full = 1``, with
        ``q~ = c q/(2V)``); ``False`` (LAKSA's default) uses the reference speed with
        ``q~ = c q/V_ref`` (no 1/2 on q).
    atan2_alpha
        Use ``atan2`` for the angle of attack instead of LAKSA's one-argument ``atan``
        (they differ only for reversed flow, ``v_A,x < 0``).
    nominal_median_length
        Median length [m] used as the nominal control ``median_length`` (the value a law
        uses when it does not set it). LAKSA's nominal ``l0 = sqrt(1 - y_A**2)`` (both
        lines of length ``L0`` at ``delta = 0``) depends on the parameters, the nominal
        controls of a model do not; the default is ``sqrt(L0**2 - Y_A**2)`` for LAKSA's
        default ``L0 = 200 m``, ``Y_A = 2.9 m``. Use :func:`nominal_median_length` to
        compute it for other parameters.
    """

    wind: str = "uniform"
    aero_full: bool = False
    atan2_alpha: bool = False
    nominal_median_length: float = DEFAULT_NOMINAL_MEDIAN_LENGTH

    def __post_init__(self) -> None:
        if self.wind not in WIND_TYPES:
            raise ValueError(f"wind must be one of {WIND_TYPES}, got {self.wind!r}")
        if not (math.isfinite(self.nominal_median_length) and self.nominal_median_length > 0):
            raise ValueError(f"nominal_median_length must be > 0 m, got {self.nominal_median_length!r}")


def nominal_median_length(line_length: float, YA: float) -> float:
    """Median length [m] for which both lines have length ``line_length`` at ``delta = 0``.

    Parameters
    ----------
    line_length
        Line length ``L0`` [m] (parameter ``lines.length``).
    YA
        Half distance between the attachment points [m] (parameter ``lines.YA``).
    """
    if not 0 < YA < line_length:
        raise ValueError("need 0 < YA < line_length")
    return math.sqrt(line_length**2 - YA**2)


def dimensionless_groups(p: dict[str, ca.SX]) -> dict[str, ca.SX]:
    """LAKSA's dimensionless parameters (``Fun_PND_KA``) from the SI ones."""
    g = p["environment.gravity"]
    m = p["kite.mass"]
    L = p["lines.length"]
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
    for k in ("XA", "YA", "ZA"):
        d[k.lower()] = p[f"lines.{k}"] / L
    d["l0"] = ca.sqrt(1 - d["ya"] ** 2)
    return d


def _aero_table(p: dict[str, ca.SX]) -> aero_mod.AeroTable:
    # KiteAcrobat steers through the line lengths only: no control-surface deflections, so
    # the control derivatives of LAKSA's table (all zero, "not implemented") are left out.
    return aero_mod.table_from_derivatives(
        {
            ("CX", "bias", 0): p["aero.Cx0"],
            ("CX", "bias", 1): p["aero.Cxalpha"],
            ("CY", "beta", 0): p["aero.Cybeta"],
            ("CZ", "bias", 0): p["aero.Cz0"],
            ("CZ", "bias", 1): p["aero.Czalpha"],
            ("Cl", "beta", 0): p["aero.Clbeta"],
            ("Cl", "p", 0): p["aero.Clp"],
            ("Cm", "bias", 0): p["aero.Cm0"],
            ("Cm", "bias", 1): p["aero.Cmalpha"],
            ("Cm", "q", 0): p["aero.Cmq"],
            ("Cn", "beta", 0): p["aero.Cnbeta"],
            ("Cn", "r", 0): p["aero.Cnr"],
        }
    )


_STATES = (
    Variable("varphi", "angle", "azimuth of the line plane about the vertical z_E"),
    Variable("gamma", "angle", "inclination of the line plane from the vertical (about y_1)"),
    Variable("eta", "angle", "rotation of the kite and lines inside the line plane (about x_1)"),
    Variable("theta", "angle", "pitch of the kite relative to the line frame S_2 (about y_2)"),
    *(Variable(f"{n}_dot", "angular_velocity", f"rate of {n}") for n in STATE_NAMES),
)

_CONTROLS = (
    Variable("median_length", "length", "length l of the median O_E O_2 of the line triangle"),
    Variable("delta", "angle", "angle between the median and the normal to A+A- in the line plane"),
    Variable("median_length_rate", "velocity", "d l / dt", derivative_of="median_length"),
    Variable("delta_rate", "angular_velocity", "d delta / dt", derivative_of="delta"),
    Variable("median_length_accel", "acceleration", "d2 l / dt2", derivative_of="median_length_rate"),
    Variable("delta_accel", "angular_acceleration", "d2 delta / dt2", derivative_of="delta_rate"),
)


def _linear_solve(M: ca.SX, F: ca.SX) -> ca.SX:
    """``M^-1 F`` for the symmetric positive definite mass matrix, by a symbolic LDL^T.

    The mass matrix mixes entries of order 1 (swing of G on the lines) and 1e-4 (pitch
    about the attachment line), cond ~ 4e4. A Jacobi-scaled Cholesky ``LDL^T`` keeps
    round-off at the level of a numeric LU (CasADi's generic SX ``solve`` loses about
    two more digits here).
    """
    n = M.size1()
    s = [1 / ca.sqrt(M[i, i]) for i in range(n)]
    A = [[M[i, j] * s[i] * s[j] for j in range(n)] for i in range(n)]
    b = [F[i] * s[i] for i in range(n)]
    L = [[ca.SX(0)] * n for _ in range(n)]
    D = [ca.SX(0)] * n
    for j in range(n):
        D[j] = A[j][j] - sum(L[j][k] ** 2 * D[k] for k in range(j))
        for i in range(j + 1, n):
            L[i][j] = (A[i][j] - sum(L[i][k] * L[j][k] * D[k] for k in range(j))) / D[j]
    z = [ca.SX(0)] * n
    for i in range(n):
        z[i] = b[i] - sum(L[i][k] * z[k] for k in range(i))
    x = [ca.SX(0)] * n
    for i in reversed(range(n)):
        x[i] = z[i] / D[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))
    return ca.vertcat(*[x[i] * s[i] for i in range(n)])


def kite_acrobat(options: KiteAcrobatOptions | None = None, **kwargs) -> Model:
    """Build the KiteAcrobat model.

    Parameters
    ----------
    options
        Build options; keyword arguments override its fields.

    Returns
    -------
    Model
        States ``(varphi, gamma, eta, theta)`` and their rates in LAKSA's order; controls
        ``(median_length, delta, median_length_rate, delta_rate, median_length_accel,
        delta_accel)``, the rates linked by ``derivative_of``.
    """
    if options is None:
        options = KiteAcrobatOptions(**kwargs)
    elif kwargs:
        options = KiteAcrobatOptions(**{**asdict(options), **kwargs})

    t = ca.SX.sym("tau")
    y = ca.SX.sym("y", 8)
    u = ca.SX.sym("u", 6)
    pvec = ca.SX.sym("p", len(PARAMETERS))
    p = {s.name: pvec[i] for i, s in enumerate(PARAMETERS)}
    d = dimensionless_groups(p)
    q, qd = y[:4], y[4:]
    varphi, gamma, eta, theta = (q[i] for i in range(4))
    xc, xcd, xcdd = u[0:2], u[2:4], u[4:6]
    ell, delta = xc[0], xc[1]

    # --- kinematics ------------------------------------------------------------------
    R1E = rot_y(gamma) @ rot_z(varphi)
    R2E = rot_x(eta) @ R1E
    RBE = rot_y(theta) @ R2E
    _, j2, k2 = unit_vectors(R2E)
    iB, jB, kB = unit_vectors(RBE)
    xa, ya, za = d["xa"], d["ya"], d["za"]

    r_O2 = ell * (ca.sin(delta) * j2 - ca.cos(delta) * k2)  # midpoint of A+ A-
    r_G = r_O2 - (xa * iB + za * kB)
    r_Ap = r_G + xa * iB + ya * jB + za * kB
    r_Am = r_G + xa * iB - ya * jB + za * kB

    v_G_E = ca.jtimes(r_G, q, qd) + ca.jtimes(r_G, xc, xcd)
    v_G = RBE @ v_G_E
    omega = body_angular_velocity(RBE, q, qd)

    # --- energies (units m g L0) -----------------------------------------------------
    iota = d["iota"]
    T_kin = 0.5 * ca.dot(v_G, v_G) + 0.5 * ca.dot(omega, iota @ omega)
    U_pot = -r_G[2]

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
    aero = aero_mod.aerodynamics(
        _aero_table(p),
        v_air,
        omega,
        mu=d["mu"],
        span=d["b"],
        chord=d["c"],
        reference_speed=d["vt"],
        full=options.aero_full,
        atan2_alpha=options.atan2_alpha,
    )

    # --- equations of motion (line tensions are workless constraint forces) -----------
    Q = generalized_forces(qd, forces=[(aero.force, v_G)], moments=[(aero.moment, omega)])
    eom = lagrange_equations(
        T_kin,
        U_pot,
        q,
        qd,
        Q,
        signals=ca.vertcat(xc, xcd),
        signal_rates=ca.vertcat(xcd, xcdd),
    )
    qdd = _linear_solve(eom.M, eom.F)
    ydot = ca.vertcat(qd, qdd)

    # generalised momenta and their rate dp/dtau = Q + dL/dq (Hamilton's equations)
    momentum = ca.gradient(T_kin, qd)
    momentum_rate = Q + ca.gradient(T_kin, q) - ca.gradient(U_pot, q)
    hamiltonian = ca.dot(momentum, qd) - T_kin + U_pot

    # --- post-processing -------------------------------------------------------------
    # written with the state derivative as an input (collocation passes its polynomial's
    # derivative, so no mass matrix is solved inside an NLP); the explicit outputs
    # substitute the ODE's right-hand side
    ydot_in = ca.SX.sym("ydot", 8)
    chain_vars = [q, qd, xc, xcd]
    chain_rates = [qd, ydot_in[4:], xcd, xcdd]
    a_G_E = total_derivative(v_G_E, chain_vars, chain_rates)
    omega_dot = total_derivative(omega, chain_vars, chain_rates)
    omega_E = RBE.T @ omega
    omega_dot_E = RBE.T @ omega_dot
    F_A_E = RBE.T @ aero.force
    M_A_E = RBE.T @ aero.moment
    W = ca.vertcat(0, 0, 1)
    len_p = ca.norm_2(r_Ap)
    len_m = ca.norm_2(r_Am)
    uAp = -r_Ap / len_p  # from A+ towards O_E
    uAm = -r_Am / len_m
    rhs_lines = a_G_E - F_A_E - W
    c = ca.dot(uAp, uAm)
    bp, bm = ca.dot(uAp, rhs_lines), ca.dot(uAm, rhs_lines)
    lam_p = (bp - c * bm) / (1 - c**2)
    lam_m = (bm - c * bp) / (1 - c**2)
    F_Ap = lam_p * uAp
    F_Am = lam_m * uAm
    M_Ap = ca.cross(r_Ap - r_G, F_Ap)
    M_Am = ca.cross(r_Am - r_G, F_Am)
    err_force = ca.mmax(ca.fabs(a_G_E - (W + F_A_E + F_Ap + F_Am)))
    moments_B = aero.moment + RBE @ (M_Ap + M_Am)
    err_moment = ca.mmax(ca.fabs(iota @ omega_dot + ca.cross(omega, iota @ omega) - moments_B))
    newton_euler_error = ca.fmax(err_force, err_moment)

    V = ca.sqrt(aero.airspeed_squared)
    outputs: list[tuple[Variable, ca.SX]] = [
        (Variable("position_G", "length", "kite centre of mass, Earth axes from O_E", 3), r_G),
        (Variable("velocity_G", "velocity", "velocity of G, Earth axes", 3), v_G_E),
        (Variable("acceleration_G", "acceleration", "acceleration of G, Earth axes", 3), a_G_E),
        (Variable("altitude", "length", "altitude of G above O_E"), -r_G[2]),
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
        (Variable("tension_A+", "force", "tension of the A+ line (Newton's law; < 0: compression)"), lam_p),
        (Variable("tension_A-", "force", "tension of the A- line (Newton's law; < 0: compression)"), lam_m),
        (Variable("force_A+", "force", "line force on the kite at A+, Earth axes", 3), F_Ap),
        (Variable("force_A-", "force", "line force on the kite at A-, Earth axes", 3), F_Am),
        (
            Variable("line_pull", "force", "pull of both lines on the ground point O_E, Earth axes", 3),
            -(F_Ap + F_Am),
        ),
        (Variable("moment_A+", "moment", "moment about G of the A+ line force, Earth axes", 3), M_Ap),
        (Variable("moment_A-", "moment", "moment about G of the A- line force, Earth axes", 3), M_Am),
        (Variable("line_length_A+", "length", "length of the line O_E A+"), len_p),
        (Variable("line_length_A-", "length", "length of the line O_E A-"), len_m),
        (Variable("median_length", "length", "median length l"), ell),
        (Variable("delta", "angle", "median angle delta"), delta),
        (Variable("position_O2", "length", "midpoint O_2 of A+ A-, Earth axes", 3), r_O2),
        (Variable("position_A+", "length", "point A+, Earth axes", 3), r_Ap),
        (Variable("position_A-", "length", "point A-, Earth axes", 3), r_Am),
        (Variable("rotation_BE", "dimensionless", "R_BE, row-major (body <- Earth)", 9), ca.vec(RBE.T)),
        wing_outline_output(
            r_G,
            RBE,
            d["b"],
            d["c"],
            p["kite.height"] / p["lines.length"],
            p["kite.tip_height"] / p["lines.length"],
        ),
        (Variable("kinetic_energy", "energy", "kinetic energy"), T_kin),
        (Variable("potential_energy", "energy", "gravitational potential energy"), U_pot),
        (
            Variable("hamiltonian", "energy", "Hamiltonian p . qdot - L (= T + U with fixed lines)"),
            hamiltonian,
        ),
        (
            Variable(
                "momentum", "angular_momentum", "generalised momenta dT/dqdot (varphi, gamma, eta, theta)", 4
            ),
            momentum,
        ),
        (
            Variable("momentum_rate", "moment", "dp/dt = Q + dL/dq (Hamilton's equations)", 4),
            momentum_rate,
        ),
        (
            Variable("newton_euler_error", "dimensionless", "max Newton-Euler residual with the tensions"),
            newton_euler_error,
        ),
    ]

    args = [t, y, u, pvec]
    names_in = ["tau", "y", "u", "p"]
    ode = ca.Function("kite_acrobat_ode", args, [ydot], names_in, ["ydot"])
    E = ca.diagcat(ca.SX.eye(4), eom.M)
    implicit = ca.Function("kite_acrobat_implicit", args, [E, ca.vertcat(qd, eom.F)], names_in, ["E", "f"])
    out_names = [v.name for v, _ in outputs]
    output_function_implicit = ca.Function(
        "kite_acrobat_outputs_implicit",
        [*args, ydot_in],
        [e for _, e in outputs],
        [*names_in, "ydot"],
        out_names,
    )
    output_function = ca.Function(
        "kite_acrobat_outputs", args, output_function_implicit(*args, ydot), names_in, out_names
    )
    energy = ca.Function("kite_acrobat_energy", args, [T_kin, U_pot], names_in, ["kinetic", "potential"])
    L = p["lines.length"]
    g = p["environment.gravity"]
    scales = ca.Function(
        "kite_acrobat_scales",
        [pvec],
        [L, ca.sqrt(L / g), p["kite.mass"] * g],
        ["p"],
        ["length", "time", "force"],
    )
    return Model(
        name="kite_acrobat",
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
        n_coordinates=4,
        nominal_controls={"median_length": options.nominal_median_length, "delta": 0.0},
        trim_guess=(0.0, math.radians(20.0), 0.0, math.radians(-10.0), 0, 0, 0, 0),
        options=asdict(options),
        citation=CITATION,
    )
