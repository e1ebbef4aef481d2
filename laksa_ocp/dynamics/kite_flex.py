"""KiteFlex: a kite or tethered drone on a tether of N rigid rods (LAKSA's KiteFlex module).

A rigid kite (or fixed-wing drone, optionally with ``rotors`` on-board rotors) is held by a
tether of ``n_rods`` identical, rigid, inelastic, massive rods joined by spherical joints
and pinned at the ground anchor. The knot ``Q`` at the top of the last rod is a point
fixed in the kite frame (the three-line bridle, described by its length ``l_b`` and two
angles ``(delta, eta)``), so the kite attitude is free. Tether length and bridle geometry
are prescribed (rheonomic) controls; the rotor spin angles are cyclic, so only their rates
are states.

Generalised coordinates and state order are LAKSA's::

    y = [gamma_1..N, varphi_1..N, theta, psi, phi,            (q, n_q = 2N + 3)
         gamma_1..N_dot, varphi_1..N_dot, theta_dot, psi_dot, phi_dot,
         lambda_1..NG_dot]                                     (u, n_u = n_q + NG)

(note the Euler angles are stored pitch, yaw, roll), all dimensionless with the tether
reference length ``L0``, the time ``sqrt(L0/g)`` and the force ``m g``.

Only the kinematics (positions as functions of ``q`` and the controls, angular
velocities), the two energies and the applied forces are written here; the mass matrix and
every inertial and rheonomic term come from :mod:`laksa_ocp.mechanics.lagrange` by AD.

References: G. Sanchez-Arriaga, A. Pastor-Rodriguez, M. Sanjurjo-Rivo, R. Schmehl, "A
Lagrangian flight simulator for airborne wind energy systems", Appl. Math. Modelling 69
(2019) 665-684, doi:10.1016/j.apm.2018.12.016; A. Pastor-Rodriguez, G. Sanchez-Arriaga,
M. Sanjurjo-Rivo, "Modeling and stability analysis of tethered kites at high altitudes",
J. Guid. Control Dyn. 40(8) (2017), doi:10.2514/1.G002550.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import casadi as ca

from ..mechanics import aero as aero_mod
from ..mechanics import aero_polynomial as aero_poly
from ..mechanics.atmosphere import ATMOSPHERES, isa_density_ratio
from ..mechanics.drawing import wing_outline_output
from ..mechanics.lagrange import generalized_forces, lagrange_equations
from ..mechanics.linalg import spd_solve
from ..mechanics.rotations import euler_321, rot_x, rot_y, rot_z
from ..mechanics.wind import WIND_TYPES
from ..model import Model, Variable
from ..model_builder import ModelBuilder, build_options, gravity_scales
from ..options import check, option
from ..parameters import ParameterSpec
from .rigid_kite import (
    energy_outputs,
    environment_groups,
    environment_specs,
    flight_limit_specs,
    inertia_specs,
    kite_aerodynamics,
    kite_groups,
    stability_derivative_specs,
    wind_field,
)

CITATION = (
    "G. Sanchez-Arriaga, A. Pastor-Rodriguez, M. Sanjurjo-Rivo, R. Schmehl, A Lagrangian flight "
    "simulator for airborne wind energy systems, Appl. Math. Modelling 69 (2019) 665-684, "
    "doi:10.1016/j.apm.2018.12.016"
)

_P = ParameterSpec

#: parameters common to every KiteFlex build (rotor parameters are added per rotor)
BASE_PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("kite.chord", "m", "mean aerodynamic chord c", 0, positive=True),
    _P("kite.span", "m", "span b", 0, positive=True),
    _P("kite.height", "m", "kite height h (drawing only)", 0),
    _P("kite.mass", "kg", "kite/drone mass m (without rotors)", 0, positive=True),
    _P("kite.area", "m^2", "wing area A", 0, positive=True),
    *inertia_specs("kite.", "x_K"),
    _P("tail.horizontal_area", "m^2", "horizontal tail area S_t", 0),
    _P("tail.arm", "m", "distance from G to the tail aerodynamic centre l_t", 0),
    _P("tail.fin_area", "m^2", "vertical fin area S_v", 0),
    _P("tail.fin_height", "m", "fin height h_v", 0),
    _P("tail.aileron_area", "m^2", "aileron area S_a", 0),
    _P("tail.aileron_arm", "m", "aileron spanwise arm y_a", 0),
    _P("tail.tail_lift_slope", "-", "corrected lift slope of the tail a_t (1/rad)", 0),
    _P("tail.fin_lift_slope", "-", "corrected lift slope of the fin a_v (1/rad)", 0),
    _P("tail.aileron_lift_slope", "-", "corrected lift slope of the ailerons a_a (1/rad)", 0),
    *stability_derivative_specs("aero."),
    *flight_limit_specs("aero."),
    *environment_specs(),
    _P("tether.length", "m", "reference tether length L0 (total length at zero reel-out)", 0, positive=True),
    _P("tether.density", "kg/m^3", "tether material density rho_t", 0),
    _P("tether.diameter", "m", "tether diameter d_t", 0, positive=True),
    _P("tether.drag_coefficient", "-", "tether cross-flow drag coefficient C_d,t", 0),
    _P("bridle.length", "m", "nominal distance l_b from G to the bridle knot Q", 0, positive=True),
    _P("bridle.elevation", "rad", "nominal bridle elevation angle delta_0 (towards +z_K)"),
)

ROTOR_PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("rotors.mass", "kg", "mass of one rotor m_G", 0),
    _P("rotors.blade_length", "m", "blade length (rotor radius) L_G", 0, positive=True),
    _P("rotors.thrust_coefficient", "-", "rotor thrust coefficient C_f", 0),
    _P("rotors.torque_coefficient", "-", "rotor torque coefficient C_m"),
)


def parameter_specs(n_rotors: int) -> tuple[ParameterSpec, ...]:
    """The parameter schema of a build with ``n_rotors`` rotors."""
    if n_rotors == 0:
        return BASE_PARAMETERS
    per_rotor = []
    for i in range(1, n_rotors + 1):
        per_rotor += [
            _P(f"rotors.x_{i}", "m", f"x_K of the hub of rotor {i} relative to G"),
            _P(f"rotors.y_{i}", "m", f"y_K of the hub of rotor {i} relative to G"),
            _P(f"rotors.z_{i}", "m", f"z_K of the hub of rotor {i} relative to G"),
            _P(f"rotors.tilt_{i}", "rad", f"tilt nu of the axis of rotor {i} from x_K (towards -z_K)"),
        ]
    return BASE_PARAMETERS + ROTOR_PARAMETERS + tuple(per_rotor)


#: LAKSA aero parameters the polynomial model replaces (the tail-volume geometry included)
_LAKSA_AERO_ONLY = ("tail.", "aero.C", "aero.stall_angle", "aero.max_sideslip")


#: frames the kite's Euler angles may be measured from (:attr:`KiteFlexOptions.attitude`)
ATTITUDE_FRAMES = ("earth", "tether")


def model_parameter_specs(options: KiteFlexOptions) -> tuple[ParameterSpec, ...]:
    """The parameter schema of a build with ``options``.

    ``aero = "laksa"``: :func:`parameter_specs`. ``aero = "polynomial"``: the same without
    LAKSA's derivatives and tail geometry (and without ``aero.reference_speed`` when the
    rates are normalised with the airspeed), plus the polynomial table of
    :mod:`laksa_ocp.mechanics.aero_polynomial`.
    """
    specs = parameter_specs(options.rotors)
    if options.aero == "laksa":
        return specs
    keep = tuple(
        s
        for s in specs
        if not s.name.startswith(_LAKSA_AERO_ONLY)
        and not (options.aero_full and s.name == "aero.reference_speed")
    )
    return keep + aero_poly.parameter_specs(options.aero_degree)


@dataclass(frozen=True)
class KiteFlexOptions:
    """Build options of :func:`kite_flex` (structural choices and LAKSA quirk switches).

    Attributes
    ----------
    n_rods
        Number of tether rods ``N`` (LAKSA ``Num.N``).
    rotors
        Number of on-board rotors ``N_G`` (0: ground generation; LAKSA ``Gen.Num``).
    wind
        ``"uniform"`` (LAKSA ``Env.Type = 0``) or ``"shear_gust"`` (``Env.Type = 1``).
    aero_full
        Normalise body rates with the airspeed (LAKSA ``Aero.Full = 1``).
    atan2_alpha
        Use ``atan2`` for the angle of attack instead of LAKSA's ``atan``.
    laksa_cy_slot
        LAKSA puts the rudder side-force derivative ``C_y,delta_r`` in the elevator slot of
        the CY array (``C_Y = C_Ybeta beta + C_y,delta_r delta_e``); ``False`` gives the
        physical ``C_y,delta_r delta_r``.
    drag_regularization
        ``eps`` in ``|v_n| = sqrt(v_n . v_n + eps**2)`` of the rod drag (keeps the AD
        derivative finite at zero normal airspeed; changes values by ``< eps**2/|v_n|``).
    min_altitude
        Floor of the altitude in the ``shear_gust`` wind law (``None``: LAKSA, no floor).
    solve
        ``"schur"`` (default): eliminate the rotor spin-rate rows analytically (their
        diagonal block of ``M`` is constant, ``m_G L_G**2/3``), then solve the well-scaled
        reduced system symbolically; ``"direct"``: symbolic solve of the full ``M``.
    linear_solve
        ``"cholesky"`` (default): Jacobi-scaled symbolic Cholesky (:func:`spd_solve`);
        ``"casadi"``: CasADi's generic symbolic ``solve`` (loses digits, kept for comparison).
    aero
        ``"laksa"`` (default): LAKSA's constant stability derivatives; ``"polynomial"``:
        coefficient polynomials in alpha given as data (``[aero_polynomial]`` table,
        :mod:`laksa_ocp.mechanics.aero_polynomial`); with it ``aero_full`` selects the
        airspeed rate normalisation.
    aero_angles
        Polynomial model only: ``"laksa"`` (``atan(w/u)``, ``asin(v/V)``) or ``"ratio"``
        (``w/u``, ``v/u``), the definition the data were made with.
    aero_degree
        Polynomial model only: highest power of alpha in every group.
    atmosphere
        ``"constant"`` (LAKSA): ``environment.air_density`` everywhere; ``"isa"``: ISA
        troposphere, ``rho(z) = rho_0 (1 - 0.0065 z/288.15)**(g/(0.0065 * 287.053) - 1)``
        with ``rho_0 = environment.air_density`` at the anchor altitude, at the kite (aero)
        and at each rod centre (drag).
    drag_points
        Points per rod at which the cross-flow drag is evaluated and applied (midpoints of
        equal pieces, each with its own velocity and wind). 1 (LAKSA): the rod centre. With
        one rod in crosswind rotation the centre point gives half the drag moment about the
        anchor (1/8 instead of 1/4 of ``Xi l**2 |v_kite|**2``); 5 points give 0.245.
    deflection_rates
        Append the controls ``aileron_rate``, ``rudder_rate``, ``elevator_rate``
        (``derivative_of`` the deflections; no equation reads them) so an optimal-control
        problem makes the deflections states and bounds their rates.
    attitude
        Reference frame of the kite's Euler angles ``(theta, psi, phi)``. ``"earth"``
        (LAKSA): Earth axes, ``R_KE = Rx(phi) Ry(theta) Rz(psi)``; singular when the nose
        points straight up or down, and ``psi`` winds by 2 pi on a loop only when the
        ground track turns fully. ``"tether"``: the frame of the last rod, ``x`` towards
        the zenith along the sphere (increasing elevation), ``y`` along increasing
        azimuth, ``z`` down the rod towards the anchor; then ``psi`` is the heading on the
        tether sphere, ``theta`` and ``phi`` stay small in crosswind flight (no
        singularity on loops), and a loop winds ``psi`` by exactly 2 pi.
    """

    n_rods: int = 3
    rotors: int = 0
    wind: str = option("uniform", choices=WIND_TYPES)
    aero_full: bool = False
    atan2_alpha: bool = False
    laksa_cy_slot: bool = True
    drag_regularization: float = 1e-12
    min_altitude: float | None = None
    solve: str = option("schur", choices=("schur", "direct"))
    linear_solve: str = option("cholesky", choices=("cholesky", "casadi"))
    aero: str = option("laksa", choices=("laksa", "polynomial"))
    aero_angles: str = option("laksa", choices=aero_poly.ANGLE_DEFINITIONS)
    aero_degree: int = 2
    atmosphere: str = option("constant", choices=ATMOSPHERES)
    deflection_rates: bool = False
    drag_points: int = 1
    attitude: str = option("earth", choices=ATTITUDE_FRAMES)

    def __post_init__(self) -> None:
        if not isinstance(self.n_rods, int) or self.n_rods < 1:
            raise ValueError(f"n_rods must be an integer >= 1, got {self.n_rods!r}")
        if not isinstance(self.rotors, int) or self.rotors < 0:
            raise ValueError(f"rotors must be an integer >= 0, got {self.rotors!r}")
        check(self)  # the choices
        if self.aero == "laksa" and self.aero_angles != "laksa":
            raise ValueError("aero_angles applies to aero = 'polynomial' only (LAKSA's model uses atan/asin)")
        if not isinstance(self.aero_degree, int) or not 0 <= self.aero_degree <= 6:
            raise ValueError(f"aero_degree must be an integer in [0, 6], got {self.aero_degree!r}")
        if not isinstance(self.drag_points, int) or self.drag_points < 1:
            raise ValueError(f"drag_points must be an integer >= 1, got {self.drag_points!r}")


def dimensionless_groups(p: dict[str, ca.SX], n_rotors: int) -> dict[str, ca.SX]:
    """LAKSA's dimensionless parameters (``Fun_PND_KF``) from the SI ones."""
    g = p["environment.gravity"]
    m = p["kite.mass"]
    L = p["tether.length"]
    rho = p["environment.air_density"]
    A = p["kite.area"]
    c, b = p["kite.chord"], p["kite.span"]
    d: dict[str, ca.SX] = kite_groups(p, L)
    d["iK"] = d.pop("iota")
    d.update(environment_groups(p, L))
    d["vt"] = p["aero.reference_speed"] / ca.sqrt(g * L)
    d["lb0"] = p["bridle.length"] / L
    d["delta0"] = p["bridle.elevation"]
    d["sigma"] = p["tether.density"] * math.pi * (p["tether.diameter"] / 2) ** 2 * L / m
    d["Xi"] = p["tether.drag_coefficient"] / 2 * rho * p["tether.diameter"] * L**2 / m
    # control-surface derivatives from the tail-volume formulas
    lt, St, Sv, hv = p["tail.arm"], p["tail.horizontal_area"], p["tail.fin_area"], p["tail.fin_height"]
    av = p["tail.fin_lift_slope"]
    d["Cmdelta_e"] = -(St * lt / (A * c)) * p["tail.tail_lift_slope"]
    d["Cydelta_r"] = (Sv / A) * av
    d["Cldelta_r"] = (Sv * hv / (A * b)) * av
    d["Cndelta_r"] = -(Sv * lt / (A * b)) * av
    d["Cldelta_a"] = (p["tail.aileron_area"] * p["tail.aileron_arm"] / (A * b)) * p["tail.aileron_lift_slope"]
    if n_rotors:
        LG = p["rotors.blade_length"]
        d["sigmaG"] = p["rotors.mass"] / m
        d["lG"] = LG / L
        d["chi"] = rho * math.pi * LG**2 * L / (2 * m)
        d["Cf"] = p["rotors.thrust_coefficient"]
        d["Cm"] = p["rotors.torque_coefficient"]
        d["dG"] = [
            ca.vertcat(p[f"rotors.x_{i}"], p[f"rotors.y_{i}"], p[f"rotors.z_{i}"]) / L
            for i in range(1, n_rotors + 1)
        ]
        d["nu"] = [p[f"rotors.tilt_{i}"] for i in range(1, n_rotors + 1)]
    return d


def _aero_table(p: dict[str, ca.SX], d: dict[str, ca.SX], options: KiteFlexOptions) -> aero_mod.AeroTable:
    # the control derivatives come from the tail-volume formulas (dimensionless groups)
    names = ("Cx0", "Cxalpha", "Cybeta", "Cz0", "Czalpha", "Clbeta", "Clp", "Cm0", "Cmalpha", "Cmq")
    tail = ("Cydelta_r", "Cldelta_a", "Cldelta_r", "Cmdelta_e", "Cndelta_r")
    return aero_mod.laksa_table(
        {**{n: p[f"aero.{n}"] for n in names + ("Cnbeta", "Cnr")}, **{n: d[n] for n in tail}},
        cy_rudder_in_elevator_slot=options.laksa_cy_slot,
    )


def _polynomial_groups(p: dict[str, ca.SX], n_rotors: int) -> dict[str, ca.SX]:
    """:func:`dimensionless_groups` of a polynomial-aero build (no LAKSA derivatives)."""
    filler = {s.name: 0.0 for s in parameter_specs(n_rotors) if s.name not in p}
    d = dimensionless_groups({**p, **filler}, n_rotors)
    for k in ("Cmdelta_e", "Cydelta_r", "Cldelta_r", "Cndelta_r", "Cldelta_a"):
        d.pop(k)
    if "aero.reference_speed" not in p:
        d.pop("vt")
    return d


_ALPHA_TEXT = {
    ("laksa", "laksa"): "angle of attack (LAKSA atan)",
    ("polynomial", "laksa"): "angle of attack atan(w/u) (as fed to the aero polynomials)",
    ("polynomial", "ratio"): "angle-of-attack ratio w/u (as fed to the aero polynomials)",
}


#: names of the four kinematic (rheonomic) controls, their quantities and their rates'
KINEMATIC_CONTROLS = (
    ("reel_out", "length", "velocity", "acceleration", "tether length minus L0 (all rods stretch equally)"),
    ("bridle_extension", "length", "velocity", "acceleration", "bridle length l_b minus its nominal value"),
    (
        "bridle_elevation_offset",
        "angle",
        "angular_velocity",
        "angular_acceleration",
        "bridle elevation delta minus its nominal value delta_0",
    ),
    (
        "bridle_azimuth",
        "angle",
        "angular_velocity",
        "angular_acceleration",
        "bridle azimuth eta (lateral steering input; LAKSA eta_0 = 0)",
    ),
)


def state_names(n_rods: int, n_rotors: int) -> list[str]:
    """LAKSA state order ``[q; u]``."""
    N = n_rods
    q = [f"gamma_{j}" for j in range(1, N + 1)] + [f"varphi_{j}" for j in range(1, N + 1)]
    q += ["theta", "psi", "phi"]
    return q + [f"{n}_dot" for n in q] + [f"lambda_{i}_dot" for i in range(1, n_rotors + 1)]


def _states(n_rods: int, n_rotors: int) -> tuple[Variable, ...]:
    names = state_names(n_rods, n_rotors)
    nq = 2 * n_rods + 3
    out = []
    for k, n in enumerate(names):
        if k < nq:
            out.append(Variable(n, "angle", f"generalised coordinate {n}"))
        elif n.startswith("lambda"):
            out.append(
                Variable(n, "angular_velocity", f"spin rate of rotor {n.split('_')[1]} (relative to kite)")
            )
        else:
            out.append(Variable(n, "angular_velocity", f"rate of {n[:-4]}"))
    return tuple(out)


def _controls(n_rotors: int, deflection_rates: bool = False) -> tuple[Variable, ...]:
    out = [Variable(n, qv, desc) for n, qv, _, _, desc in KINEMATIC_CONTROLS]
    out += [Variable(f"{n}_rate", qr, f"d/dt {n}", derivative_of=n) for n, _, qr, _, _ in KINEMATIC_CONTROLS]
    out += [
        Variable(f"{n}_acceleration", qa, f"d2/dt2 {n}", derivative_of=f"{n}_rate")
        for n, _, _, qa, _ in KINEMATIC_CONTROLS
    ]
    out += [
        Variable(f"motor_torque_{i}", "moment", f"motor-controller torque of rotor {i} (brakes the rotor)")
        for i in range(1, n_rotors + 1)
    ]
    out += [
        Variable("aileron", "angle", "aileron deflection delta_a"),
        Variable("rudder", "angle", "rudder deflection delta_r"),
        Variable("elevator", "angle", "elevator deflection delta_e"),
    ]
    if deflection_rates:
        out += [
            Variable(f"{n}_rate", "angular_velocity", f"d/dt {n} (read by no equation)", derivative_of=n)
            for n in ("aileron", "rudder", "elevator")
        ]
    return tuple(out)


def tether_frame(gamma: ca.SX, varphi: ca.SX) -> ca.SX:
    """Rotation from Earth axes to the frame of a rod (rows: its axes in Earth axes).

    ``x``: towards the zenith along the sphere (increasing elevation ``gamma``), ``y``:
    increasing azimuth ``varphi``, ``z``: the rod direction, towards its lower end.
    """
    cg, sg, cp, sp = ca.cos(gamma), ca.sin(gamma), ca.cos(varphi), ca.sin(varphi)
    return ca.vertcat(
        ca.horzcat(sg * cp, sg * sp, -cg),
        ca.horzcat(-sp, cp, 0),
        ca.horzcat(cg * cp, cg * sp, sg),
    )


def _rod_direction(gamma: ca.SX, varphi: ca.SX) -> ca.SX:
    """Unit vector e_j along the rod, from its upper to its lower end (Earth axes)."""
    return ca.vertcat(ca.cos(gamma) * ca.cos(varphi), ca.cos(gamma) * ca.sin(varphi), ca.sin(gamma))


@dataclass
class _Pose:
    """Kinematics of a KiteFlex build: positions (functions of ``q`` and the stand-ins
    ``cs`` of the kinematic controls), velocities and angular velocities, Earth axes
    unless named ``_K`` (kite axes)."""

    e: list  # rod directions, from the upper to the lower end
    nodes: list  # tether nodes, the anchor first
    centres: list  # rod centres
    R_KE: ca.SX  # Earth -> kite axes
    b_K: ca.SX  # bridle knot -> G, kite axes (with a minus: G -> Q is -b_K)
    r_K: ca.SX  # kite centre of mass
    axes: list  # rotor axes, kite axes
    r_G: list  # rotor hubs
    velocity: object  # r -> dr/dtau along the state and the control stand-ins
    v_R: list
    v_K: ca.SX
    v_G: list
    omega_K: ca.SX
    omega_R: list
    omega_G: list


def _kinematics(q: ca.SX, w: ca.SX, cs: ca.SX, cds: ca.SX, d: dict, options: KiteFlexOptions) -> _Pose:
    N, NG = options.n_rods, options.rotors
    nq = 2 * N + 3
    wq, lam_d = w[:nq], w[nq:]
    gam, vphi = q[:N], q[N : 2 * N]
    theta, psi, phi = q[2 * N], q[2 * N + 1], q[2 * N + 2]
    gam_d, vphi_d = wq[:N], wq[N : 2 * N]
    theta_d, psi_d, phi_d = wq[2 * N], wq[2 * N + 1], wq[2 * N + 2]
    e = [_rod_direction(gam[j], vphi[j]) for j in range(N)]
    nodes = [ca.SX.zeros(3)]
    centres = []
    for j in range(N):
        centres.append(nodes[-1] - cs[0] / 2 * e[j])
        nodes.append(nodes[-1] - cs[0] * e[j])
    R_rel = rot_x(phi) @ rot_y(theta) @ rot_z(psi)
    R_KE = R_rel if options.attitude == "earth" else R_rel @ tether_frame(gam[N - 1], vphi[N - 1])
    b_K = -cs[1] * ca.vertcat(ca.cos(cs[2]) * ca.cos(cs[3]), ca.cos(cs[2]) * ca.sin(cs[3]), ca.sin(cs[2]))
    r_K = nodes[-1] + R_KE.T @ b_K
    axes, r_G = [], []
    for i in range(NG):
        nu_i = d["nu"][i]
        axes.append(ca.vertcat(ca.cos(nu_i), 0, -ca.sin(nu_i)))
        r_G.append(r_K + R_KE.T @ d["dG"][i])
    z = ca.vertcat(q, cs)
    zd = ca.vertcat(wq, cds)

    def velocity(r: ca.SX) -> ca.SX:
        return ca.jtimes(r, z, zd)

    omega_K = ca.vertcat(
        phi_d - psi_d * ca.sin(theta),
        theta_d * ca.cos(phi) + psi_d * ca.cos(theta) * ca.sin(phi),
        -theta_d * ca.sin(phi) + psi_d * ca.cos(theta) * ca.cos(phi),
    )
    if options.attitude == "tether":  # plus the rotation of the last rod's frame
        gN, gN_d, pN_d = gam[N - 1], gam_d[N - 1], vphi_d[N - 1]
        omega_T = ca.vertcat(-pN_d * ca.cos(gN), -gN_d, pN_d * ca.sin(gN))  # tether-frame axes
        omega_K = omega_K + R_rel @ omega_T
    omega_R = [
        ca.vertcat(vphi_d[j] * ca.sin(gam[j]), -gam_d[j], vphi_d[j] * ca.cos(gam[j])) for j in range(N)
    ]
    return _Pose(
        e=e,
        nodes=nodes,
        centres=centres,
        R_KE=R_KE,
        b_K=b_K,
        r_K=r_K,
        axes=axes,
        r_G=r_G,
        velocity=velocity,
        v_R=[velocity(r) for r in centres],
        v_K=velocity(r_K),
        v_G=[velocity(r) for r in r_G],
        omega_K=omega_K,
        omega_R=omega_R,
        omega_G=[omega_K + lam_d[i] * axes[i] for i in range(NG)],
    )


def _rotor_inertia(a: ca.SX) -> ca.SX:
    """Inertia of a rotor disc about its hub, over ``m_G L_G**2``, for the axis ``a``."""
    return (ca.DM.eye(3) - a @ a.T) / 6 + a @ a.T / 3


def _energies(k: _Pose, cs: ca.SX, d: dict, options: KiteFlexOptions) -> tuple[ca.SX, ca.SX]:
    """Kinetic and potential energy of the kite, the rods and the rotors."""
    sigma, iK = d["sigma"], d["iK"]
    T_kin = 0.5 * ca.dot(k.v_K, k.v_K) + 0.5 * ca.dot(k.omega_K, iK @ k.omega_K)
    for j in range(options.n_rods):
        # slender rod: inertia diag(0, 1, 1)/12 of (mass x length^2) in rod axes
        rot = (k.omega_R[j][1] ** 2 + k.omega_R[j][2] ** 2) / 12
        T_kin += 0.5 * sigma * cs[0] * (ca.dot(k.v_R[j], k.v_R[j]) + cs[0] ** 2 * rot)
    U_pot = -k.r_K[2] - sigma * cs[0] * sum(r[2] for r in k.centres)
    for i in range(options.rotors):
        ioG = _rotor_inertia(k.axes[i])
        T_kin += (
            0.5
            * d["sigmaG"]
            * (ca.dot(k.v_G[i], k.v_G[i]) + d["lG"] ** 2 * ca.dot(k.omega_G[i], ioG @ k.omega_G[i]))
        )
        U_pot += -d["sigmaG"] * k.r_G[i][2]
    return T_kin, U_pot


@dataclass
class _Loads:
    """Applied forces: the kite's aerodynamics, the rod drag, the rotors, and the pairs
    ``(force, velocity)`` / ``(moment, angular velocity)`` of the generalised forces."""

    aero: aero_mod.AeroResult
    wind_K: ca.SX
    m_MC: ca.SX  # motor-controller torques on the kite, kite axes
    rod_drag: list
    rotor_thrust: list
    rotor_torque: list
    rotor_air_power: list
    forces: list
    moments: list


def _kite_aerodynamics(
    p: dict, d: dict, k: _Pose, wind_K: ca.SX, defl: dict, options: KiteFlexOptions, at_density
):
    v_air = k.R_KE @ (k.v_K - wind_K)
    if options.aero == "laksa":
        return kite_aerodynamics(
            _aero_table(p, d, options),
            v_air,
            k.omega_K,
            d,
            mu=at_density(d["mu"], k.r_K),
            deflections=defl,
            full=options.aero_full,
            atan2_alpha=options.atan2_alpha,
        )
    return aero_poly.polynomial_aerodynamics(
        aero_poly.PolynomialTable.from_parameters(p, options.aero_degree),
        v_air,
        k.omega_K,
        mu=at_density(d["mu"], k.r_K),
        span=d["b"],
        chord=d["c"],
        reference_speed=d.get("vt"),
        deflections={"aileron": defl["delta_a"], "elevator": defl["delta_e"], "rudder": defl["delta_r"]},
        angles=options.aero_angles,
        rates="airspeed" if options.aero_full else "reference_speed",
        atan2_alpha=options.atan2_alpha,
    )


def _loads(
    t: ca.SX, p: dict, d: dict, k: _Pose, cs: ca.SX, xi: ca.SX, defl: dict, options: KiteFlexOptions
) -> _Loads:
    N, NG = options.n_rods, options.rotors
    wind_at = wind_field(options.wind, t, p, d, options.min_altitude)

    def at_density(value: ca.SX, r: ca.SX) -> ca.SX:
        """``value`` (proportional to the air density) at the altitude of point ``r``."""
        if options.atmosphere == "constant":
            return value
        return value * isa_density_ratio(-r[2] * p["tether.length"], p["environment.gravity"])

    wind_K = wind_at(k.r_K)
    aero = _kite_aerodynamics(p, d, k, wind_K, defl, options, at_density)
    m_MC = ca.SX.zeros(3)
    for i in range(NG):
        m_MC += xi[i] * k.axes[i]
    forces = [(k.R_KE.T @ aero.force, k.v_K)]
    moments = [(aero.moment + m_MC, k.omega_K)]
    eps2 = options.drag_regularization**2
    rod_drag = []
    K = options.drag_points
    for j in range(N):
        tj = -k.e[j]
        if K == 1:
            points, piece = [(k.centres[j], k.v_R[j])], cs[0]
        else:  # midpoints of K equal pieces, each with its own (stretching) velocity and wind
            points = [(k.nodes[j] - (i + 0.5) / K * cs[0] * k.e[j], None) for i in range(K)]
            points, piece = [(r, k.velocity(r)) for r, _ in points], cs[0] / K
        pieces = []
        for r, v in points:
            v_a = v - wind_at(r)
            v_n = v_a - ca.dot(v_a, tj) * tj
            f = -at_density(d["Xi"], r) * piece * ca.sqrt(ca.dot(v_n, v_n) + eps2) * v_n
            pieces.append(f)
            forces.append((f, v))
        rod_drag.append(pieces[0] if K == 1 else sum(pieces[1:], pieces[0]))
    rotor_thrust, rotor_torque, rotor_air_power = [], [], []
    for i in range(NG):
        a = k.axes[i]
        v_perp = ca.dot(a, k.R_KE @ (k.v_G[i] - wind_at(k.r_G[i])))
        f_G = -d["chi"] * d["Cf"] * v_perp**2 * a
        m_G = d["lG"] * d["chi"] * d["Cm"] * v_perp**2 * a
        rotor_thrust.append(f_G)
        rotor_torque.append(m_G)
        # power the axial drag takes from the air-relative flow through the disc
        rotor_air_power.append(d["chi"] * d["Cf"] * v_perp**2 * v_perp)
        forces.append((k.R_KE.T @ f_G, k.v_G[i]))
        moments.append((m_G - xi[i] * a, k.omega_G[i]))
    return _Loads(aero, wind_K, m_MC, rod_drag, rotor_thrust, rotor_torque, rotor_air_power, forces, moments)


def _accelerations(M: ca.SX, F: ca.SX, options: KiteFlexOptions) -> ca.SX:
    """``dw/dtau`` from ``M dw/dtau = F`` (see :attr:`KiteFlexOptions.solve`)."""
    nq, NG = 2 * options.n_rods + 3, options.rotors
    _solve = ca.solve if options.linear_solve == "casadi" else spd_solve
    if not (NG and options.solve == "schur"):
        return _solve(M, F)
    A = M[:nq, :nq]
    B = M[:nq, nq:]
    Dg = ca.vertcat(*[M[nq + i, nq + i] for i in range(NG)])
    Fq, Fl = F[:nq], F[nq:]
    Binv = B @ ca.diag(1 / Dg)
    wq_dot = _solve(A - Binv @ B.T, Fq - Binv @ Fl)
    wl_dot = (Fl - B.T @ wq_dot) / Dg
    return ca.vertcat(wq_dot, wl_dot)


@dataclass
class _JointForces:
    """Forces between the bodies, recovered from Newton-Euler with the accelerations."""

    a_K: ca.SX
    omega_K_dot: ca.SX
    tension_cols: list  # joint forces, node by node from the ground
    F_RK: ca.SX  # tether on the kite, Earth axes
    M_RK: ca.SX  # tether moment about G, kite axes
    F_GK: ca.SX  # rotors on the kite, Earth axes
    M_GK: ca.SX  # rotor moments about G, kite axes
    moment_error: ca.SX


def _joint_forces(
    k: _Pose, loads: _Loads, d: dict, y: ca.SX, w_dot: ca.SX, cs, cds, c_dd, xi, options
) -> _JointForces:
    N, NG = options.n_rods, options.rotors
    nq = 2 * N + 3
    q, w = y[:nq], y[nq:]
    wq, lam_d = w[:nq], w[nq:]
    sigma, iK = d["sigma"], d["iK"]
    lt, lt_d = cs[0], cds[0]
    zz = ca.vertcat(q, w, cs, cds)
    zzd = ca.vertcat(wq, w_dot, cds, c_dd)

    def acc(v: ca.SX) -> ca.SX:
        return ca.jtimes(v, zz, zzd)

    a_K = acc(k.v_K)
    a_R = [acc(v) for v in k.v_R]
    e_z = ca.DM([0, 0, 1])
    F_TK = a_K - e_z - (k.R_KE.T @ loads.aero.force)
    F_GK = ca.SX.zeros(3)
    omega_K_dot = ca.jtimes(k.omega_K, ca.vertcat(q, w), ca.vertcat(wq, w_dot))
    M_GK = ca.SX.zeros(3)
    for i in range(NG):
        a = k.axes[i]
        F_TG = d["sigmaG"] * (acc(k.v_G[i]) - e_z) - k.R_KE.T @ (loads.rotor_thrust[i])
        F_GK -= F_TG
        IG = d["sigmaG"] * d["lG"] ** 2 * _rotor_inertia(a)
        oG = k.omega_G[i]
        oG_dot = w_dot[nq + i] * a + omega_K_dot + ca.cross(k.omega_K, lam_d[i] * a)
        M_TG = IG @ oG_dot + ca.cross(oG, IG @ oG) - (loads.rotor_torque[i]) + xi[i] * a
        M_GK += -M_TG - ca.cross(d["dG"][i], k.R_KE @ F_TG)
    F_RK = F_TK - F_GK
    F_plus = [None] * N
    F_minus = [None] * N
    F_plus[N - 1] = -F_RK
    for j in range(N - 1, -1, -1):
        F_TR = sigma * lt * (a_R[j] - e_z) - (loads.rod_drag[j]) + sigma * lt_d * k.v_R[j]
        F_minus[j] = F_TR - F_plus[j]
        if j > 0:
            F_plus[j - 1] = -F_minus[j]
    M_RK = ca.cross(-(k.b_K), k.R_KE @ F_RK)
    M_TK = iK @ omega_K_dot + ca.cross(k.omega_K, iK @ k.omega_K) - (loads.aero.moment) - loads.m_MC
    return _JointForces(
        a_K=a_K,
        omega_K_dot=omega_K_dot,
        tension_cols=[-F_minus[0]] + F_plus,
        F_RK=F_RK,
        M_RK=M_RK,
        F_GK=F_GK,
        M_GK=M_GK,
        moment_error=ca.norm_inf(M_TK - M_RK - M_GK),
    )


def _outputs(
    b: ModelBuilder, k: _Pose, loads: _Loads, jf: _JointForces, d: dict, energies, cs, cds, xi, options
):
    """The named outputs of a KiteFlex build."""
    N, NG = options.n_rods, options.rotors
    nq = 2 * N + 3
    lam_d = b.y[2 * nq :]
    aero, R_KE, r_K = loads.aero, k.R_KE, k.r_K
    tension_mag = [ca.norm_2(f) for f in jf.tension_cols]
    T_kin, U_pot, H = energies
    reel_speed = N * cds[0]
    b.outputs(
        [
            ("tension_ground", "force", "tether tension at the ground anchor |Tension(:,1)|", tension_mag[0]),
            ("tension_kite", "force", "tether tension at the bridle knot |Tension(:,N+1)|", tension_mag[-1]),
            (
                "tensions",
                "force",
                "tension magnitudes at the N+1 nodes, ground to kite",
                ca.vertcat(*tension_mag),
            ),
            (
                "tether_forces",
                "force",
                "joint forces (LAKSA Tension), Earth axes, node by node from the ground",
                ca.vertcat(*jf.tension_cols),
            ),
            ("node_positions", "length", "tether nodes r_N0..r_NN, Earth axes", ca.vertcat(*k.nodes)),
            ("rod_centres", "length", "rod centres, Earth axes", ca.vertcat(*k.centres)),
            ("rod_drag", "force", "drag on each rod, Earth axes", ca.vertcat(*loads.rod_drag)),
            ("position_knot", "length", "bridle knot Q, Earth axes", k.nodes[-1]),
            ("position_kite", "length", "kite centre of mass G, Earth axes", r_K),
            wing_outline_output(r_K, R_KE, d["b"], d["c"], what="the wing (flat planform)"),
            ("velocity_kite", "velocity", "velocity of G, Earth axes", k.v_K),
            ("wind_kite", "velocity", "wind velocity at G, Earth axes", loads.wind_K),
            (
                "tether_axis_cosine",
                "dimensionless",
                "cosine of the angle between the kite's up axis -z_K and the anchor-to-G direction",
                -ca.dot(R_KE[2, :].T, r_K) / ca.norm_2(r_K),
            ),
            ("acceleration_kite", "acceleration", "acceleration of G, Earth axes", jf.a_K),
            ("altitude", "length", "altitude of G above the anchor", -r_K[2]),
            ("euler_angles", "angle", "yaw, pitch, roll (3-2-1) of the kite", euler_321(R_KE)),
            ("angular_velocity_body", "angular_velocity", "kite angular velocity, kite axes", k.omega_K),
            (
                "angular_acceleration_body",
                "angular_acceleration",
                "kite angular acceleration, kite axes",
                jf.omega_K_dot,
            ),
            ("alpha", "angle", _ALPHA_TEXT[(options.aero, options.aero_angles)], aero.alpha),
            ("beta", "angle", "sideslip angle", aero.beta),
            ("airspeed", "velocity", "airspeed |v_A| at G", ca.sqrt(aero.airspeed_squared)),
            ("aero_force_body", "force", "kite aerodynamic force, kite axes (LAKSA FA_K)", aero.force),
            ("aero_force", "force", "kite aerodynamic force, Earth axes", R_KE.T @ aero.force),
            ("aero_moment_body", "moment", "aerodynamic moment about G, kite axes (LAKSA MA_K)", aero.moment),
            (
                "tether_force_on_kite",
                "force",
                "force of the tether on the kite, Earth axes (LAKSA FR_K)",
                jf.F_RK,
            ),
            ("tether_moment_on_kite", "moment", "tether moment about G, kite axes (LAKSA MR_K)", jf.M_RK),
            ("tether_length", "length", "total tether length N l_t", N * cs[0]),
            ("rod_length", "length", "length of each rod l_t", cs[0]),
            ("reel_speed", "velocity", "reel-out speed N dl_t/dt (positive out)", reel_speed),
            (
                "winch_power",
                "power",
                "mechanical winch power |T_ground| x reel speed (positive reel-out)",
                tension_mag[0] * reel_speed,
            ),
            *energy_outputs(T_kin, U_pot),
            ("jacobi_energy", "energy", "LAKSA's H = u.dT/du - T + U", H),
            (
                "newton_euler_error",
                "dimensionless",
                "|kite Euler equation - tether and rotor moments|_inf",
                jf.moment_error,
            ),
        ]
    )
    if options.aero == "polynomial":
        b.output(
            "aero_coefficients",
            "dimensionless",
            "CX, CY, CZ, Cl, Cm, Cn of the polynomial model (body FRD axes)",
            aero.coefficients,
        )
    if not NG:
        return
    air_power = loads.rotor_air_power
    b.outputs(
        [
            ("rotor_speeds", "angular_velocity", "rotor spin rates relative to the kite", lam_d),
            (
                "rotor_power",
                "power",
                "mechanical power of the motor-generators sum(xi_i lambda_i_dot)",
                ca.dot(xi, lam_d),
            ),
            (
                "rotor_air_power",
                "power",
                "power the rotors' axial drag takes from the relative air, sum(|f_G,i| v_perp,i) "
                "(an upper bound of what the generators can extract)",
                sum(air_power[1:], air_power[0]),
            ),
            (
                "rotor_power_margins",
                "power",
                "per rotor: drag power |f_G,i| v_perp,i minus generator power xi_i lambda_i_dot "
                "(>= 0: the generator takes no more than the rotor removes from the air)",
                ca.vertcat(*[air_power[i] - xi[i] * lam_d[i] for i in range(NG)]),
            ),
            (
                "rotor_thrust",
                "force",
                "axial rotor forces along a_i (negative: drag), per rotor",
                ca.vertcat(*[ca.dot(k.axes[i], loads.rotor_thrust[i]) for i in range(NG)]),
            ),
            (
                "rotor_aero_torque",
                "moment",
                "aerodynamic rotor torques along a_i, per rotor",
                ca.vertcat(*[ca.dot(k.axes[i], loads.rotor_torque[i]) for i in range(NG)]),
            ),
            (
                "rotor_force_on_kite",
                "force",
                "force of the rotors on the kite, Earth axes (LAKSA FG_K)",
                jf.F_GK,
            ),
            ("rotor_moment_on_kite", "moment", "rotor moment about G, kite axes (LAKSA MG_K)", jf.M_GK),
        ]
    )


def kite_flex(options: KiteFlexOptions | None = None, **kwargs) -> Model:
    """Build the KiteFlex model.

    Parameters
    ----------
    options
        Build options; keyword arguments (``n_rods``, ``rotors``, ``wind``, ...) override
        its fields.

    Returns
    -------
    Model
        States in LAKSA's order (``gamma_j``, ``varphi_j``, ``theta``, ``psi``, ``phi``,
        their rates, the rotor spin rates); controls: the four kinematic controls
        (``reel_out``, ``bridle_extension``, ``bridle_elevation_offset``,
        ``bridle_azimuth``), their rates and accelerations, ``motor_torque_i`` and the
        three deflections.
    """
    options = build_options(KiteFlexOptions, options, kwargs)
    N, NG = options.n_rods, options.rotors
    nq, nu = 2 * N + 3, 2 * N + 3 + NG
    b = ModelBuilder(
        "kite_flex",
        states=_states(N, NG),
        controls=_controls(NG, options.deflection_rates),
        parameters=model_parameter_specs(options),
        citation=CITATION,
    )
    p, uc = b.p, b.u
    d = dimensionless_groups(p, NG) if options.aero == "laksa" else _polynomial_groups(p, NG)
    q, w = b.y[:nq], b.y[nq:]

    # --- controls (dimensionless) -> LAKSA's c = [l_t, l_b, delta, eta] --------------
    cv, cr, ca_ = uc[0:4], uc[4:8], uc[8:12]
    xi = uc[12 : 12 + NG]
    defl = {"delta_a": uc[12 + NG], "delta_r": uc[13 + NG], "delta_e": uc[14 + NG]}
    c = ca.vertcat((1 + cv[0]) / N, d["lb0"] + cv[1], d["delta0"] + cv[2], cv[3])
    c_d = ca.vertcat(cr[0] / N, cr[1], cr[2], cr[3])
    c_dd = ca.vertcat(ca_[0] / N, ca_[1], ca_[2], ca_[3])
    # Kinematics, energies and forces are written with stand-in symbols cs = c and
    # cds = dc/dtau; the equations of motion treat [cs; cds] as rheonomic signals with
    # rates [c_d; c_dd], and both are replaced by the control expressions at the end.
    cs = ca.SX.sym("c", 4)
    cds = ca.SX.sym("cdot", 4)

    # --- kinematics, energies, forces ------------------------------------------------
    k = _kinematics(q, w, cs, cds, d, options)
    T_kin, U_pot = _energies(k, cs, d, options)
    loads = _loads(b.t, p, d, k, cs, xi, defl, options)
    Q = generalized_forces(w, forces=loads.forces, moments=loads.moments)

    # --- equations of motion by AD ---------------------------------------------------
    lam = ca.SX.sym("lambda", NG)  # cyclic rotor angles (appear nowhere)
    # T depends on cds through the velocities, so d/dt(dT/du) contains
    # d(dT/du)/d(cds) * c_dd: the signals are [c; cdot] with rates [cdot; cddot].
    eom = lagrange_equations(
        T_kin,
        U_pot,
        ca.vertcat(q, lam),
        w,
        Q,
        signals=ca.vertcat(cs, cds),
        signal_rates=ca.vertcat(cds, c_dd),
    )
    ydot = ca.vertcat(w[:nq], _accelerations(eom.M, eom.F, options))

    # --- post-processing: with the accelerations of b.ydot ----------------------------
    jf = _joint_forces(k, loads, d, b.y, b.ydot[nq:], cs, cds, c_dd, xi, options)
    # Jacobi energy H = u.p - L with p = dT/du (LAKSA's "Hamiltonian")
    H = ca.dot(w, ca.gradient(T_kin, w)) - T_kin + U_pot
    _outputs(b, k, loads, jf, d, (T_kin, U_pot, H), cs, cds, xi, options)
    guess = [math.pi / 4] * N + [0.0] * N + [math.radians(15), 0.0, 0.0] + [0.0] * nu
    return b.build(
        ode=ydot,
        implicit=(ca.diagcat(ca.SX.eye(nq), eom.M), ca.vertcat(w[:nq], eom.F)),
        energy=(T_kin, U_pot),
        substitute=([cs, cds], [c, c_d]),  # the stand-ins by the control expressions
        scales=gravity_scales(p["tether.length"], p["environment.gravity"], p["kite.mass"]),
        n_coordinates=nq,
        trim_guess=guess,
        options=asdict(options),
    )
