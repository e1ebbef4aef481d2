"""Control laws and equilibrium procedures of LAKSA's KiteFlex module.

:class:`LaksaKiteFlexLaw` reproduces LAKSA's ``Fun_Control_KF`` control types (0 fixed, 1
periodic reel and steering, 2 target deflections, 3 equilibrium aileron, 4 linear reel,
5 PID closed loop on the control surfaces (``Fun_PID``), 6 figure-of-eight steering) with
LAKSA's dimensionless ``Control.*`` settings (amplitudes and frequencies in units of the
dimensionless time ``tau``). A problem file names it ``law = "laksa_kite_flex"``
(reader: :mod:`laksa_ocp.inputs.laws`).

:func:`laksa_equilibrium` reproduces LAKSA's equilibrium procedures
(``Equilibrium_GroGen_KF``: unknowns ``gamma_j, theta``; ``Equilibrium_FlyGen_KF``:
unknowns ``gamma_j, theta``, the common motor torque ``xi`` and the aileron, with the
rotor spin rates fixed at a target) by exact Newton on the generalised-force balance
``RHS`` (rows of the implicit form), and :func:`kite_flex_equilibrium` runs the procedure a
problem's law names. A full-state Newton (``Problem.equilibrium``) works for ground
generation, but with rotors the spin rates are neutral (zero Jacobian columns), so the
fly-gen equilibrium needs this subset procedure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..dynamics.kite_flex import dimensionless_groups, kite_flex
from ..model import Model
from ..results import Equilibrium
from ..system import System
from ..trim import TrimOptions, equilibrium_result, newton
from .base import ControlLaw, LawContext, LawExpressions

#: LAKSA's hard-coded closed-loop target pitch (``Target_Trajectories``, type 0), rad
LAKSA_TARGET_PITCH = 0.137906823298247

#: LAKSA's ``Fun_PID`` gains for the surfaces mode: (I on e, P on de/dtau, D on d2e/dtau2)
LAKSA_PID_GAINS = {
    "aileron": ("phi", 20.0, 10.0, 10.0),
    "rudder": ("psi", -20.0, -10.0, -10.0),
    "elevator": ("theta", -10.0, 0.0, 0.0),
}

CONTROL_TYPES = (0, 1, 2, 3, 4, 5, 6)
PROCEDURES = ("ground_gen", "fly_gen")


def _sizes(model: Model) -> tuple[int, int]:
    return int(model.options["n_rods"]), int(model.options["rotors"])


@dataclass(frozen=True)
class LaksaKiteFlexLaw(ControlLaw):
    """LAKSA's KiteFlex control law (``Fun_Control_KF``, ``Fun_PID``).

    Every type starts from the defaults: tether length ``L0`` (``l_t = 1/N``), nominal
    bridle, ``eta = 0``, every motor torque ``motor_torque``, zero deflections and zero
    rates. Then:

    * 0: nothing else;
    * 1: ``l_t = (1 + eps_lt sin(ome_lt tau))/N`` and ``eta = eps_eta sin(ome_eta tau)``;
    * 2: the deflections are the targets ``(aileron, rudder, elevator)``;
    * 3: only the aileron target (rudder = elevator = 0), LAKSA's equilibrium type;
    * 4: ``l_t = (1 + eps_lt tau)/N``;
    * 5: the deflections are three law states ``delta_a, delta_r, delta_e`` driven by
      LAKSA's PID on the attitude error (surfaces mode, ``CL.Target.Control = 0``; target
      a constant attitude ``(target_pitch, 0, 0)``) with its saturation switch;
    * 6: figure-of-eight steering, ``eta`` piecewise linear between ``-+eps_eta`` with
      period ``2 (TL + TC)``.

    Rates and accelerations of the kinematic controls follow by AD of the expressions.

    Attributes
    ----------
    type
        LAKSA ``Control.Type``.
    eps_lt, ome_lt, eps_eta, ome_eta, TL, TC
        LAKSA ``Control.*`` (dimensionless, time in ``tau``; ``eps_eta`` in rad).
    motor_torque
        Torque of every motor controller, N m (LAKSA ``Target.xi_Rotor``).
    aileron, rudder, elevator
        Target deflections, rad (LAKSA ``Target.delta_*``).
    target_pitch
        Pitch target of the PID (type 5), rad.
    pid_gains
        ``{surface: (tracked angle, I, P, D)}`` (type 5).
    saturation
        Deflection limit of the PID switch, rad (30 deg).
    saturation_step
        Look-ahead of the switch: the rate is zeroed when
        ``|zeta + saturation_step * zeta_dot| > saturation`` (LAKSA: 0.01).
    equilibrium
        Equilibrium procedure of the problem: ``"ground_gen"``, ``"fly_gen"`` or ``None``.
    rotor_speed
        Target rotor spin rate for the fly-gen procedure, rad/s (LAKSA ``Target.Ome_Rotor``).
    """

    type: int = 0
    eps_lt: float = 0.0
    ome_lt: float = 0.0
    eps_eta: float = 0.0
    ome_eta: float = 0.0
    TL: float = 1.5
    TC: float = 1.2
    motor_torque: float = 0.0
    aileron: float = 0.0
    rudder: float = 0.0
    elevator: float = 0.0
    target_pitch: float = LAKSA_TARGET_PITCH
    pid_gains: dict = field(default_factory=lambda: dict(LAKSA_PID_GAINS))
    saturation: float = math.radians(30.0)
    saturation_step: float = 0.01
    equilibrium: str | None = None
    rotor_speed: float = 0.0

    def __post_init__(self) -> None:
        if self.type not in CONTROL_TYPES:
            raise ValueError(f"type must be one of {CONTROL_TYPES}, got {self.type!r}")
        if self.equilibrium is not None and self.equilibrium not in PROCEDURES:
            raise ValueError(f"equilibrium must be one of {PROCEDURES} or None")

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("delta_a", "delta_r", "delta_e") if self.type == 5 else ()

    def initial_states(self) -> list[float]:
        return [self.aileron, 0.0, 0.0] if self.type == 5 else []

    def state_quantities(self, model: Model) -> list[str]:
        return ["angle"] * len(self.state_names)

    def equilibrium_procedure(self):
        """LAKSA's ground-gen / fly-gen procedure when the problem names one."""
        if self.equilibrium is None:
            return None
        return kite_flex_equilibrium

    def _deflections(self) -> tuple[float, float, float]:
        if self.type == 2:
            return self.aileron, self.rudder, self.elevator
        if self.type in (3, 5):
            return self.aileron, 0.0, 0.0
        return 0.0, 0.0, 0.0

    def frozen_controls(self, model: Model) -> dict[str, float]:
        """Controls at ``tau = 0`` with zero rates (SI)."""
        _, NG = _sizes(model)
        out = {f"motor_torque_{i}": self.motor_torque for i in range(1, NG + 1)}
        out.update(zip(("aileron", "rudder", "elevator"), self._deflections(), strict=True))
        if self.type == 6:
            out["bridle_azimuth"] = -self.eps_eta
        return out

    def period(self, model: Model, p: np.ndarray) -> float | None:
        """Type 6: ``2 (TL + TC)``; type 1: ``2 pi / omega`` when the reel and bridle
        sinusoids share their frequency (or only one is active); else ``None``."""
        if self.type == 6:
            return 2 * (self.TL + self.TC)
        if self.type == 1:
            omegas = {
                abs(w) for e, w in ((self.eps_lt, self.ome_lt), (self.eps_eta, self.ome_eta)) if e and w
            }
            if len(omegas) == 1:
                return 2 * math.pi / omegas.pop()
        return None

    def breakpoints(self, model: Model, p: np.ndarray, tau0: float, tau1: float) -> list[float]:
        """Type 6: the kinks of ``eta`` (``TC``, ``TC + TL``, ``2 TC + TL``, ``Tp``, plus
        multiples of ``Tp``) inside ``(tau0, tau1)``, where its rate jumps."""
        if self.type != 6:
            return []
        Tp = 2 * (self.TL + self.TC)
        base = (self.TC, self.TC + self.TL, 2 * self.TC + self.TL, Tp)
        out = []
        for k in range(math.floor(tau0 / Tp) - 1, math.ceil(tau1 / Tp) + 1):
            out += [b + k * Tp for b in base if tau0 < b + k * Tp < tau1]
        return sorted(out)

    def _steering(self, tau: ca.SX) -> ca.SX:
        TL, TC, eL = self.TL, self.TC, self.eps_eta
        Tp = 2 * (TL + TC)
        tp = ca.if_else(tau > Tp, tau - ca.floor(tau / Tp) * Tp, tau)
        slope = 2 * eL / TL
        return ca.if_else(
            tp < TC,
            -eL,
            ca.if_else(
                tp < TC + TL,
                -eL + slope * (tp - TC),
                ca.if_else(tp < 2 * TC + TL, eL, eL - slope * (tp - 2 * TC - TL)),
            ),
        )

    def build(self, ctx: LawContext) -> LawExpressions:
        model = ctx.model
        N, NG = _sizes(model)
        nq = 2 * N + 3
        tau = ctx.tau
        idx = model.control_index
        u = [ca.SX(0)] * model.n_controls
        torque = ctx.to_dimensionless(ca.SX(self.motor_torque), "moment")
        for i in range(1, NG + 1):
            u[idx(f"motor_torque_{i}")] = torque
        for name, val in zip(("aileron", "rudder", "elevator"), self._deflections(), strict=True):
            u[idx(name)] = ca.SX(val)

        def kinematic(name: str, expr: ca.SX) -> None:
            rate = ca.jacobian(expr, tau)
            u[idx(name)] = expr
            u[idx(f"{name}_rate")] = rate
            u[idx(f"{name}_acceleration")] = ca.jacobian(rate, tau)

        # LAKSA's Control.* are dimensionless and used with tau; reel_out = N l_t - 1
        if self.type == 1:
            kinematic("reel_out", self.eps_lt * ca.sin(self.ome_lt * tau))
            kinematic("bridle_azimuth", self.eps_eta * ca.sin(self.ome_eta * tau))
        elif self.type == 4:
            kinematic("reel_out", self.eps_lt * tau)
        elif self.type == 6:
            kinematic("bridle_azimuth", self._steering(tau))
        zdot = ca.SX(0, 1)
        if self.type == 5:
            zeta = ctx.z
            for k, name in enumerate(("aileron", "rudder", "elevator")):
                u[idx(name)] = zeta[k]
            uv = ca.vertcat(*u)
            ydot = model.ode(tau, ctx.y, uv, ctx.p)
            pos = {"theta": 2 * N, "psi": 2 * N + 1, "phi": 2 * N + 2}
            target = {"theta": self.target_pitch, "psi": 0.0, "phi": 0.0}
            rates = []
            for k, name in enumerate(("aileron", "rudder", "elevator")):
                angle, gi, gp, gd = self.pid_gains[name]
                j = pos[angle]
                e = target[angle] - ctx.y[j]
                de = -ctx.y[nq + j]
                dde = -ydot[nq + j]
                r = gi * e + gp * de + gd * dde
                r = ca.if_else(ca.fabs(zeta[k] + r * self.saturation_step) > self.saturation, 0.0, r)
                rates.append(r)
            return LawExpressions(u=uv, zdot=ca.vertcat(*rates))
        return LawExpressions(u=ca.vertcat(*u), zdot=zdot)


# --- equilibrium procedures ----------------------------------------------------------


def laksa_equilibrium(
    model: Model,
    p: np.ndarray,
    law: LaksaKiteFlexLaw,
    procedure: str,
    *,
    guess: np.ndarray | None = None,
    tau0: float = 0.0,
    options: TrimOptions | None = None,
) -> Equilibrium:
    """LAKSA's symmetric equilibrium (``Equilibrium_GroGen_KF`` / ``Equilibrium_FlyGen_KF``).

    Parameters
    ----------
    model
        A ``kite_flex`` model. The wind is forced to ``"uniform"`` as LAKSA does.
    p
        Parameters (SI).
    law
        The problem's law: its frozen controls (ground-gen keeps them, LAKSA keeps the
        caller's control type) and, for fly-gen, its ``rotor_speed``.
    procedure
        ``"ground_gen"``: unknowns ``[gamma_1..N, theta]``, equations ``RHS`` rows of
        ``gamma_j`` and ``theta``. ``"fly_gen"``: LAKSA forces control type 3; unknowns
        ``[gamma_1..N, theta, xi, delta_a]`` (one torque for all rotors), equations the
        ``gamma_j``, pitch, roll and *first* rotor rows; spin rates fixed at
        ``law.rotor_speed``. All other states are zero.
    guess
        Initial unknowns; default LAKSA's (``gamma = pi/4``, ``theta = 15 deg``,
        ``xi = l_G chi C_m v_w**2``, ``delta_a = -4 xi/(mu v_w**2 b C_l,delta_a)``).
    tau0
        Evaluation time.
    options
        Newton settings (default ``tol = 1e-14`` on the RHS rows).

    Returns
    -------
    Equilibrium
        Full state, the controls used (including ``xi`` and the aileron for fly-gen),
        and the exact-Jacobian eigenvalues of the open-loop model.
    """
    if procedure not in PROCEDURES:
        raise ValueError(f"procedure must be one of {PROCEDURES}")
    N, NG = _sizes(model)
    nq = 2 * N + 3
    m = model if model.options["wind"] == "uniform" else kite_flex(**{**model.options, "wind": "uniform"})
    p = np.asarray(p, float)
    if procedure == "ground_gen":
        u_base = m.control_vector(law.frozen_controls(m), p)
    else:
        if NG == 0:
            raise ValueError("the fly_gen procedure needs a model with rotors")
        law3 = replace(law, type=3)
        u_base = m.control_vector(law3.frozen_controls(m), p)
    L, T, F = m.reference_scales(p)
    zs = ca.SX.sym("z", N + 1 + (2 if procedure == "fly_gen" else 0))
    y = ca.SX.zeros(m.n_states)
    y[:N] = zs[:N]
    y[2 * N] = zs[N]
    u = ca.SX(ca.DM(u_base))
    rows = list(range(N)) + [2 * N]
    if procedure == "fly_gen":
        for i in range(NG):
            y[2 * nq + i] = law.rotor_speed * T
            u[m.control_index(f"motor_torque_{i + 1}")] = zs[N + 1]
        u[m.control_index("aileron")] = zs[N + 2]
        rows += [2 * N + 2, nq]
    _, f = m.implicit(tau0, y, u, ca.DM(p))
    res = ca.vertcat(*[f[nq + r] for r in rows])
    R = ca.Function("laksa_eq_residual", [zs], [res])
    J = ca.Function("laksa_eq_jacobian", [zs], [ca.jacobian(res, zs)])
    if guess is None:
        z0 = [math.pi / 4] * N + [math.radians(15.0)]
        if procedure == "fly_gen":
            ps = ca.SX.sym("p", m.n_parameters)
            dd = dimensionless_groups({s.name: ps[i] for i, s in enumerate(m.parameters)}, NG)
            xi0 = dd["lG"] * dd["chi"] * dd["Cm"] * dd["vw"] ** 2
            da0 = -4 * xi0 / (dd["mu"] * dd["vw"] ** 2 * dd["b"] * dd["Cldelta_a"])
            z0 += [float(v) for v in ca.Function("g", [ps], [xi0, da0])(p)]
        guess = np.array(z0)
    o = options or TrimOptions(tol=1e-14, stall_accept=1e-11)
    r = newton(R, J, np.asarray(guess, float), (), o)
    yv = np.asarray(ca.Function("y", [zs], [y])(r.y)).ravel()
    uv = np.asarray(ca.Function("u", [zs], [u])(r.y)).ravel()
    return equilibrium_result(model, p, yv, uv, tau0=tau0, iterations=r.iterations, history=r.history)


def equilibrium_targets(model: Model, p: np.ndarray, eq: Equilibrium) -> dict[str, float]:
    """``motor_torque`` (N m, rotor 1) and ``aileron`` (rad) of a fly-gen equilibrium."""
    _, NG = _sizes(model)
    out = {"aileron": float(eq.controls[model.control_index("aileron")])}
    if NG:
        xi = float(eq.controls[model.control_index("motor_torque_1")])
        out["motor_torque"] = xi * model.si_factor("moment", p)
    return out


def kite_flex_equilibrium(problem, *, tau0: float = 0.0) -> Equilibrium:
    """Run the equilibrium procedure named by a KiteFlex problem's law.

    Parameters
    ----------
    problem
        A :class:`~laksa_ocp.problems.Problem` whose law is a :class:`LaksaKiteFlexLaw`
        with ``equilibrium`` set.
    """
    law = problem.law
    if not isinstance(law, LaksaKiteFlexLaw) or law.equilibrium is None:
        raise ValueError("the problem's law names no KiteFlex equilibrium procedure")
    return laksa_equilibrium(problem.model, problem.p, law, law.equilibrium, tau0=tau0)


def system_jacobian(system: System, tau: float, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Exact Jacobian ``d(dx/dtau)/dx`` of a closed-loop system (e.g. with the PID states)."""
    xs = ca.SX.sym("x", system.n_states)
    f = system.rhs(tau, xs, np.asarray(p, float))
    return np.asarray(ca.Function("J", [xs], [ca.jacobian(f, xs)])(np.asarray(x, float)))
