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

from ..docstrings import fill
from ..mechanics import aero as aero_mod
from ..mechanics.lagrange import generalized_forces, lagrange_equations, total_derivative
from ..mechanics.linalg import spd_solve
from ..mechanics.rotations import body_angular_velocity, rot_x, rot_y, rot_z, unit_vectors
from ..mechanics.wind import WIND_TYPES
from ..model import Model, Variable
from ..model_builder import ModelBuilder, build_options, gravity_scales
from ..options import check, option
from ..parameters import ParameterSpec
from . import rigid_kite as rk

CITATION = (
    "G. Sanchez-Arriaga, M. Garcia-Villalba, R. Schmehl, Modeling and dynamics of a two-line kite, "
    "Applied Mathematical Modelling 47 (2017) 473-486, doi:10.1016/j.apm.2017.03.030"
)

_P = ParameterSpec

PARAMETERS: tuple[ParameterSpec, ...] = (
    *rk.rigid_kite_specs("kite."),
    *rk.stability_derivative_specs("aero."),
    *rk.flight_limit_specs("aero."),
    *rk.environment_specs(),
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

    wind: str = option("uniform", choices=WIND_TYPES)
    aero_full: bool = False
    atan2_alpha: bool = False
    nominal_median_length: float = DEFAULT_NOMINAL_MEDIAN_LENGTH

    def __post_init__(self) -> None:
        check(self)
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
    L = p["lines.length"]
    d: dict[str, ca.SX] = {**rk.kite_groups(p, L), **rk.environment_groups(p, L)}
    d["vt"] = p["aero.reference_speed"] / ca.sqrt(p["environment.gravity"] * L)
    for k in ("XA", "YA", "ZA"):
        d[k.lower()] = p[f"lines.{k}"] / L
    d["l0"] = ca.sqrt(1 - d["ya"] ** 2)
    return d


def _aero_table(p: dict[str, ca.SX]) -> aero_mod.AeroTable:
    # KiteAcrobat steers through the line lengths only: no control-surface deflections, so
    # the control derivatives of LAKSA's table (all zero, "not implemented") are left out.
    names = ("Cx0", "Cxalpha", "Cybeta", "Cz0", "Czalpha", "Clbeta", "Clp", "Cm0", "Cmalpha", "Cmq")
    return aero_mod.laksa_table({n: p[f"aero.{n}"] for n in names + ("Cnbeta", "Cnr")})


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


@fill
def kite_acrobat(options: KiteAcrobatOptions | None = None, **kwargs) -> Model:
    """Build the KiteAcrobat model.

    %(factory_parameters)s

    Returns
    -------
    Model
        States ``(varphi, gamma, eta, theta)`` and their rates in LAKSA's order; controls
        ``(median_length, delta, median_length_rate, delta_rate, median_length_accel,
        delta_accel)``, the rates linked by ``derivative_of``.
    """
    options = build_options(KiteAcrobatOptions, options, kwargs)

    b = ModelBuilder(
        "kite_acrobat", states=_STATES, controls=_CONTROLS, parameters=PARAMETERS, citation=CITATION
    )
    t, y, u, p = b.t, b.y, b.u, b.p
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
    T_kin, U_pot = rk.rigid_kite_energies(v_G, omega, iota, r_G)

    # --- aerodynamics ----------------------------------------------------------------
    vw_E = rk.wind_field(options.wind, t, p, d)(r_G)
    aero = rk.kite_aerodynamics(
        _aero_table(p), v_G - RBE @ vw_E, omega, d, full=options.aero_full, atan2_alpha=options.atan2_alpha
    )

    # --- equations of motion (line tensions are workless constraint forces) -----------
    Q = generalized_forces(qd, forces=[(aero.force, v_G)], moments=[(aero.moment, omega)])
    signals, signal_rates = ca.vertcat(xc, xcd), ca.vertcat(xcd, xcdd)
    eom = lagrange_equations(T_kin, U_pot, q, qd, Q, signals=signals, signal_rates=signal_rates)
    # generalised momenta and their rate dp/dtau = Q + dL/dq (Hamilton's equations)
    momentum = ca.gradient(T_kin, qd)
    momentum_rate = Q + ca.gradient(T_kin, q) - ca.gradient(U_pot, q)
    hamiltonian = ca.dot(momentum, qd) - T_kin + U_pot

    # --- post-processing: with the accelerations of b.ydot ----------------------------
    chain_vars = [q, qd, xc, xcd]
    chain_rates = [qd, b.ydot[4:], xcd, xcdd]
    a_G_E = total_derivative(v_G_E, chain_vars, chain_rates)
    omega_dot = total_derivative(omega, chain_vars, chain_rates)
    F_A_E = RBE.T @ aero.force
    W = ca.vertcat(0, 0, 1)
    lines = rk.line_pair(r_Ap, r_Am, r_G, a_G_E - F_A_E - W)  # from A+- to O_E
    lam_p, lam_m, F_Ap, F_Am = lines.tension_plus, lines.tension_minus, lines.force_plus, lines.force_minus
    M_Ap, M_Am = lines.moment_plus, lines.moment_minus
    error = rk.newton_euler_error(
        a_G_E, W + F_A_E + F_Ap + F_Am, iota, omega, omega_dot, aero.moment + RBE @ (M_Ap + M_Am)
    )
    b.outputs(rk.rigid_kite_outputs("O_E", r_G, v_G_E, a_G_E, RBE, omega, omega_dot, aero, vw_E))
    b.outputs(
        [
            ("tension_A+", "force", "tension of the A+ line (Newton's law; < 0: compression)", lam_p),
            ("tension_A-", "force", "tension of the A- line (Newton's law; < 0: compression)", lam_m),
            *rk.line_force_outputs({"A+": F_Ap, "A-": F_Am}),
            ("line_pull", "force", "pull of both lines on the ground point O_E, Earth axes", -(F_Ap + F_Am)),
            *rk.line_moment_outputs({"A+": M_Ap, "A-": M_Am}),
            ("line_length_A+", "length", "length of the line O_E A+", lines.length_plus),
            ("line_length_A-", "length", "length of the line O_E A-", lines.length_minus),
            ("median_length", "length", "median length l", ell),
            ("delta", "angle", "median angle delta", delta),
            ("position_O2", "length", "midpoint O_2 of A+ A-, Earth axes", r_O2),
            *rk.point_outputs({"A+": r_Ap, "A-": r_Am}),
            *rk.drawing_outputs(r_G, RBE, d, p, p["lines.length"]),
            *rk.energy_outputs(T_kin, U_pot),
            ("hamiltonian", "energy", "Hamiltonian p . qdot - L (= T + U with fixed lines)", hamiltonian),
            (
                "momentum",
                "angular_momentum",
                "generalised momenta dT/dqdot (varphi, gamma, eta, theta)",
                momentum,
            ),
            ("momentum_rate", "moment", "dp/dt = Q + dL/dq (Hamilton's equations)", momentum_rate),
            ("newton_euler_error", "dimensionless", "max Newton-Euler residual with the tensions", error),
        ]
    )
    # the mass matrix mixes entries of order 1 (swing of G on the lines) and 1e-4 (pitch
    # about the attachment line), cond ~ 4e4: a Jacobi-scaled Cholesky keeps the digits
    return b.build(
        ode=ca.vertcat(qd, spd_solve(eom.M, eom.F)),
        implicit=(ca.diagcat(ca.SX.eye(4), eom.M), ca.vertcat(qd, eom.F)),
        energy=(T_kin, U_pot),
        scales=gravity_scales(p["lines.length"], p["environment.gravity"], p["kite.mass"]),
        n_coordinates=4,
        nominal_controls={"median_length": options.nominal_median_length, "delta": 0.0},
        trim_guess=(0.0, math.radians(20.0), 0.0, math.radians(-10.0), 0, 0, 0, 0),
        options=asdict(options),
    )
