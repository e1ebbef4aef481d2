"""Periodic orbits of closed-loop systems: shooting with exact sensitivities, Floquet multipliers.

Any :class:`~laksa_ocp.system.System` (a model closed by a control law, state
``x = [y; z]``) is handled the same way:

* :class:`FlowMap` integrates one period with CVODES, **segment by segment** between the
  law's breakpoints (times where a control rate jumps, e.g. the kinks of LAKSA's
  figure-of-eight steering law), so the integrator is restarted at each discontinuity of
  the right-hand side. Each segment is integrated in a scaled time ``s`` in ``[0, 1]`` with
  its start and duration as integrator parameters, so one CasADi integrator serves every
  segment, period and parameter vector.
* :func:`monodromy` gives ``x(tau0 + T)`` and the state-transition matrix
  ``M = dx(tau0 + T)/dx(tau0)`` from CasADi's forward sensitivities of the integrator chain
  (exact to the integration tolerance, no finite differences).
* :func:`floquet_multipliers` returns the eigenvalues of ``M`` as a :class:`Floquet` result.
* :func:`find_periodic_orbit` runs Newton shooting on ``x(tau0 + T) - x(tau0) = 0``: with the
  period fixed (a time-periodic law) or, for an autonomous system, free with a phase
  condition. It returns a :class:`PeriodicOrbit` with the orbit's trajectory.

All times are dimensionless (``tau``), states in the system's (LAKSA) scaling.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .docstrings import fill
from .exceptions import ProblemError, SimulationError
from .interrupts import failure_text
from .options import option
from .results import Trajectory
from .simulate import SimulationOptions, simulate, trajectory_from_states
from .system import System

STATUSES = ("converged", "max_iterations", "stalled", "integrator_failure", "singular")


@dataclass(frozen=True)
class PeriodicOptions:
    """Settings of the shooting integrations and of the Newton correction.

    Attributes
    ----------
    rtol, atol
        CVODES tolerances of every one-period integration (with or without
        sensitivities). The sensitivities are part of the error control.
    max_steps
        Maximum internal steps per segment.
    linear_solver
        CasADi linear solver of the BDF Newton iterations (``"csparse"``, as
        :class:`~laksa_ocp.simulate.SimulationOptions`).
    second_order_correction
        CasADi's second-order terms in the Newton matrix of the augmented
        (sensitivity) system. They change only the convergence of CVODES' inner Newton
        iterations, not the result; off by default because they triple the cost.
    tol
        The orbit is converged when the periodicity error
        ``max_k |x_k(tau0 + T) - x_k(tau0)|`` is at most ``tol``.
    max_iter
        Maximum Newton corrections.
    min_step
        Smallest step fraction of the backtracking line search on the periodicity error.
    """

    rtol: float = 1e-10
    atol: float = 1e-10
    max_steps: int = 500_000
    linear_solver: str = "csparse"
    second_order_correction: bool = False
    tol: float = 1e-9
    max_iter: int = 10
    min_step: float = 1.0 / 64

    def __post_init__(self) -> None:
        if not (0 < self.rtol < 1 and 0 < self.atol < 1):
            raise ValueError("rtol and atol must be in (0, 1)")
        if self.tol <= 0 or self.max_iter < 0 or not 0 < self.min_step <= 1:
            raise ValueError("tol must be > 0, max_iter >= 0 and min_step in (0, 1]")

    def integrator_options(self) -> dict[str, Any]:
        """CVODES options of the segment integrator."""
        return {
            "abstol": self.atol,
            "reltol": self.rtol,
            "max_num_steps": self.max_steps,
            "linear_solver": self.linear_solver,
            "second_order_correction": self.second_order_correction,
        }


def is_autonomous(system: System) -> bool:
    """True if the closed-loop right-hand side does not depend on time (structurally)."""
    tau = ca.SX.sym("tau")
    x = ca.SX.sym("x", system.n_states)
    p = ca.SX.sym("p", system.model.n_parameters)
    return not ca.depends_on(system.rhs(tau, x, p), tau)


@fill
class FlowMap:
    """The map ``x(tau0) -> x(tau0 + T)`` of a system, with its exact Jacobian.

    Parameters
    ----------
    %(closed_loop_system)s
    %(integration_options)s

    Notes
    -----
    The segment boundaries are ``tau0``, the law's breakpoints inside the period
    (:meth:`~laksa_ocp.laws.base.ControlLaw.breakpoints`) and ``tau0 + T``.
    """

    def __init__(self, system: System, options: PeriodicOptions | None = None):
        self.system = system
        self.options = options or PeriodicOptions()
        n, n_p = system.n_states, system.model.n_parameters
        x = ca.SX.sym("x", n)
        s = ca.SX.sym("s")
        start, length = ca.SX.sym("start"), ca.SX.sym("length")
        p = ca.SX.sym("p", n_p)
        ode = length * system.rhs(start + length * s, x, p)
        dae = {"x": x, "t": s, "p": ca.vertcat(start, length, p), "ode": ode}
        self._segment = ca.integrator(
            "periodic_segment", "cvodes", dae, 0.0, 1.0, self.options.integrator_options()
        )
        self._chains: dict[int, tuple[ca.Function, ca.Function]] = {}

    def segments(self, p: np.ndarray, period: float, tau0: float = 0.0) -> np.ndarray:
        """Segment boundaries ``[tau0, b_1, ..., tau0 + period]`` (dimensionless)."""
        if not period > 0:
            raise ValueError(f"period must be positive, got {period!r}")
        t1 = tau0 + period
        eps = 1e-12 * max(1.0, abs(t1))
        inner = self.system.law.breakpoints(self.system.model, np.asarray(p, float), tau0, t1)
        inner = sorted(b for b in inner if tau0 + eps < b < t1 - eps)
        return np.array([tau0, *inner, t1], dtype=float)

    def _chain(self, k: int) -> tuple[ca.Function, ca.Function]:
        """``(x0, p, starts, lengths) -> xf`` over ``k`` segments, and with ``dxf/dx0``."""
        if k not in self._chains:
            n, n_p = self.system.n_states, self.system.model.n_parameters
            x0 = ca.MX.sym("x0", n)
            p = ca.MX.sym("p", n_p)
            starts, lengths = ca.MX.sym("starts", k), ca.MX.sym("lengths", k)
            xk = x0
            for j in range(k):
                xk = self._segment(x0=xk, p=ca.vertcat(starts[j], lengths[j], p))["xf"]
            args, names = [x0, p, starts, lengths], ["x0", "p", "starts", "lengths"]
            plain = ca.Function("flow", args, [xk], names, ["xf"])
            sens = ca.Function("flow_sens", args, [xk, ca.jacobian(xk, x0)], names, ["xf", "M"])
            self._chains[k] = (plain, sens)
        return self._chains[k]

    def _call(self, which: int, x0: np.ndarray, p: np.ndarray, period: float, tau0: float):
        x0 = np.asarray(x0, float).ravel()
        if x0.size != self.system.n_states:
            raise ValueError(f"x0 has {x0.size} entries, system has {self.system.n_states} states")
        b = self.segments(p, period, tau0)
        f = self._chain(len(b) - 1)[which]
        try:
            return f(x0, np.asarray(p, float), b[:-1], np.diff(b))
        except RuntimeError as exc:
            last = failure_text(exc)
            raise SimulationError(f"cvodes failed over one period from tau = {tau0:g}: {last}") from None

    def __call__(self, x0: np.ndarray, p: np.ndarray, period: float, tau0: float = 0.0) -> np.ndarray:
        """``x(tau0 + period)`` from ``x(tau0) = x0`` (no sensitivities).

        Raises
        ------
        SimulationError
            If the integrator fails.
        """
        return np.asarray(self._call(0, x0, p, period, tau0)).ravel()

    def with_jacobian(
        self, x0: np.ndarray, p: np.ndarray, period: float, tau0: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """``x(tau0 + period)`` and the monodromy ``dx(tau0 + period)/dx0`` (forward sensitivities)."""
        xf, M = self._call(1, x0, p, period, tau0)
        return np.asarray(xf).ravel(), np.asarray(M)

    def trajectory(
        self, x0: np.ndarray, p: np.ndarray, period: float, tau0: float = 0.0, step: float | None = None
    ) -> Trajectory:
        """The orbit over one period as a :class:`~laksa_ocp.results.Trajectory`.

        Output grid: ``tau0 + k step`` plus the segment boundaries; each segment is a
        separate :func:`~laksa_ocp.simulate.simulate` call, so the integrator restarts at
        every breakpoint as in the shooting.
        """
        step = period / 200 if step is None else step
        b = self.segments(p, period, tau0)
        n = max(1, int(round(period / step)))
        grid = np.unique(np.round(np.concatenate([tau0 + np.linspace(0.0, period, n + 1), b]), 12))
        o = self.options
        sim = SimulationOptions(
            rtol=o.rtol, atol=o.atol, max_steps=o.max_steps, linear_solver=o.linear_solver
        )
        Y, taus = [np.asarray(x0, float).ravel()], [grid[0]]
        status, message = "completed", f"one period from tau = {tau0:g} to {tau0 + period:g}"
        for a, c in zip(b[:-1], b[1:], strict=True):
            g = grid[(grid >= a - 1e-12) & (grid <= c + 1e-12)]
            seg = simulate(self.system, p, Y[-1], g, sim, meta={})
            Y.extend(seg.y[1:])
            taus.extend(seg.tau[1:])
            if not seg.completed:
                status, message = seg.status, seg.message
                break
        meta = {"integrator": "cvodes", "rtol": o.rtol, "atol": o.atol, "segments": b.tolist()}
        return trajectory_from_states(
            self.system, p, np.asarray(taus), np.vstack(Y), status=status, message=message, meta=meta
        )


@fill
def monodromy(
    system: System,
    x0: np.ndarray,
    period: float,
    p: np.ndarray,
    *,
    tau0: float = 0.0,
    options: PeriodicOptions | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Final state and monodromy matrix of one period.

    Parameters
    ----------
    system
        Closed-loop system (state ``x = [y; z]``).
    x0
        State at ``tau0``.
    period
        Integration span ``T`` (dimensionless).
    p
        Parameter vector (SI, model order).
    tau0
        Initial time (matters for time-varying laws).
    %(integration_options)s

    Returns
    -------
    xf, M
        ``x(tau0 + T)`` and ``M = dx(tau0 + T)/dx(tau0)`` (``n x n``), the latter from the
        integrator's forward sensitivities.

    Raises
    ------
    SimulationError
        If the integrator fails.
    """
    return FlowMap(system, options).with_jacobian(x0, p, period, tau0)


def finite_difference_monodromy(
    system: System,
    x0: np.ndarray,
    period: float,
    p: np.ndarray,
    *,
    h: float = 1e-6,
    tau0: float = 0.0,
    options: PeriodicOptions | None = None,
    flow: FlowMap | None = None,
) -> np.ndarray:
    """Central-difference monodromy ``(x(T; x0 + h e_j) - x(T; x0 - h e_j)) / 2h``.

    A check of :func:`monodromy` (and the method of LAKSA's corrector). Each entry carries
    an error of about ``tolerance / h`` from the integrations plus ``O(h**2)``.
    """
    flow = flow or FlowMap(system, options)
    x0 = np.asarray(x0, float).ravel()
    cols = []
    for j in range(x0.size):
        e = np.zeros_like(x0)
        e[j] = h
        cols.append((flow(x0 + e, p, period, tau0) - flow(x0 - e, p, period, tau0)) / (2 * h))
    return np.column_stack(cols)


@dataclass(frozen=True)
class Floquet:
    """Floquet multipliers of a periodic orbit.

    Attributes
    ----------
    multipliers
        Eigenvalues of the monodromy, sorted by modulus (largest first).
    period
        Orbit period ``T`` (dimensionless).
    autonomous
        Whether the system is autonomous (then one multiplier is 1 in exact arithmetic).
    trivial_index
        Index in :attr:`multipliers` of the trivial multiplier (the one closest to 1) for
        an autonomous system, else ``None``.
    """

    multipliers: np.ndarray
    period: float
    autonomous: bool = False
    trivial_index: int | None = None

    @property
    def exponents(self) -> np.ndarray:
        """Floquet exponents ``log(mu)/T`` (dimensionless, principal branch; ``-inf`` for mu = 0)."""
        with np.errstate(divide="ignore"):
            return np.log(self.multipliers.astype(complex)) / self.period

    @property
    def nontrivial(self) -> np.ndarray:
        """The multipliers without the trivial one."""
        if self.trivial_index is None:
            return self.multipliers
        return np.delete(self.multipliers, self.trivial_index)

    @property
    def trivial_error(self) -> float | None:
        """``|mu_trivial - 1|`` (a check of the orbit and of the monodromy), or ``None``."""
        if self.trivial_index is None:
            return None
        return float(abs(self.multipliers[self.trivial_index] - 1.0))

    @property
    def spectral_radius(self) -> float:
        """Largest modulus of the nontrivial multipliers."""
        nt = self.nontrivial
        return float(np.max(np.abs(nt))) if nt.size else 0.0

    @property
    def stable(self) -> bool:
        """Linearly (orbitally, if autonomous) asymptotically stable: every nontrivial ``|mu| < 1``."""
        return self.spectral_radius < 1.0

    def summary(self) -> str:
        """The multipliers as a plain-text table."""
        head = f"{'#':>3} {'multiplier':>32} {'|mu|':>11} {'exponent Re [1/tau]':>20}"
        rows = [head, "-" * len(head)]
        ex = self.exponents
        for k, m in enumerate(self.multipliers):
            tag = "  (trivial)" if k == self.trivial_index else ""
            rows.append(
                f"{k + 1:>3} {m.real:>+15.8g} {m.imag:>+15.8g}j {abs(m):>11.4e} {ex[k].real:>20.6g}{tag}"
            )
        verdict = "STABLE" if self.stable else "UNSTABLE"
        rows.append(f"Orbit {verdict}: largest nontrivial |mu| = {self.spectral_radius:.6g}")
        return "\n".join(rows)


def floquet_from_monodromy(M: np.ndarray, period: float, *, autonomous: bool = False) -> Floquet:
    """:class:`Floquet` result from a monodromy matrix."""
    mu = np.linalg.eigvals(np.asarray(M, float))
    mu = mu[np.lexsort((-mu.imag, -np.abs(mu)))]
    trivial = int(np.argmin(np.abs(mu - 1.0))) if autonomous else None
    return Floquet(multipliers=mu, period=float(period), autonomous=autonomous, trivial_index=trivial)


def floquet_multipliers(
    system: System,
    x0: np.ndarray,
    period: float,
    p: np.ndarray,
    *,
    tau0: float = 0.0,
    autonomous: bool | None = None,
    options: PeriodicOptions | None = None,
) -> Floquet:
    """Floquet multipliers of the orbit through ``x0`` (eigenvalues of :func:`monodromy`).

    Parameters
    ----------
    system, x0, period, p, tau0, options
        As :func:`monodromy`; ``x0`` should lie on a periodic orbit of that period.
    autonomous
        Identify the trivial multiplier; default: detected from the right-hand side
        (:func:`is_autonomous`).
    """
    _, M = monodromy(system, x0, period, p, tau0=tau0, options=options)
    auto = is_autonomous(system) if autonomous is None else autonomous
    return floquet_from_monodromy(M, period, autonomous=auto)


@dataclass
class PeriodicOrbit:
    """Result of :func:`find_periodic_orbit`.

    Attributes
    ----------
    x0
        Initial state of the orbit at ``tau0`` (the last iterate if not converged).
    period
        Period ``T`` (dimensionless; seconds via :attr:`period_s`).
    tau0
        Initial time.
    error
        Periodicity error ``max_k |x_k(tau0 + T) - x_k(tau0)|`` at :attr:`x0`.
    initial_error
        The same at the guess.
    iterations
        Newton corrections made.
    status
        ``"converged"``, ``"max_iterations"``, ``"stalled"`` (no step reduced the
        error), ``"integrator_failure"`` or ``"singular"`` (Newton matrix).
    message
        What happened, in words.
    floquet
        Multipliers at :attr:`x0` (``None`` if the integration failed there).
    trajectory
        The orbit over one period (``None`` if not requested).
    monodromy
        The monodromy matrix at :attr:`x0`.
    history
        Periodicity error after each iteration (first entry: the guess).
    time_scale
        Seconds per unit of tau.
    state_names
        Names of the entries of :attr:`x0`.
    timings
        Wall-clock seconds: ``"monodromy"`` (each), ``"total"``.
    """

    x0: np.ndarray
    period: float
    tau0: float
    error: float
    initial_error: float
    iterations: int
    status: str
    message: str
    floquet: Floquet | None
    trajectory: Trajectory | None
    monodromy: np.ndarray | None
    history: list[float]
    time_scale: float
    state_names: list[str]
    timings: dict[str, Any] = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def period_s(self) -> float:
        """Period in seconds."""
        return self.period * self.time_scale

    def summary(self, si_state: Mapping[str, float] | None = None) -> str:
        """Plain-text report: status, errors, initial state, multipliers.

        Parameters
        ----------
        si_state
            Initial state by name in SI (from :func:`orbit_state_si`); default the
            dimensionless values.
        """
        lines = [
            f"Periodic orbit: {self.status} ({self.message})",
            f"  period T = {self.period:.10g} tau = {self.period_s:.6g} s",
            f"  periodicity error max|x(T) - x(0)|: {self.initial_error:.3e} (guess) -> "
            f"{self.error:.3e} after {self.iterations} Newton step(s)",
            "Initial state:",
        ]
        if si_state is None:
            for name, v in zip(self.state_names, self.x0, strict=True):
                lines.append(f"  {name:<16s} {v:+.12g}")
        else:
            for name, (v, unit) in si_state.items():
                lines.append(f"  {name:<16s} {v:+18.10g} {unit}")
        if self.floquet is not None:
            lines.append("Floquet multipliers:")
            lines.append(self.floquet.summary())
        return "\n".join(lines)


def orbit_state_si(system: System, p: np.ndarray, x0: np.ndarray) -> dict[str, tuple[float, str]]:
    """Initial state by name in physical units (angles in deg, rates in deg/s or SI)."""
    traj = trajectory_from_states(system, p, np.array([0.0]), np.asarray(x0, float)[None, :])
    out = {}
    for name in system.state_names:
        v, unit = float(np.asarray(traj[name]).ravel()[0]), traj.units[name]
        if unit in ("rad", "rad/s"):
            v, unit = math.degrees(v), unit.replace("rad", "deg")
        out[name] = (v, unit)
    return out


def _error(xf: np.ndarray, x0: np.ndarray) -> float:
    d = xf - x0
    return float(np.max(np.abs(d))) if np.all(np.isfinite(d)) else math.inf


def find_periodic_orbit(
    system: System,
    x_guess: np.ndarray,
    period: float,
    p: np.ndarray,
    free_period: bool = False,
    *,
    tau0: float = 0.0,
    options: PeriodicOptions | None = None,
    trajectory_step: float | None = None,
    with_trajectory: bool = True,
) -> PeriodicOrbit:
    """Periodic orbit by Newton shooting with the exact monodromy.

    Fixed period (a law periodic in time): Newton on ``r(x0) = x(tau0 + T; x0) - x0``,
    step ``(M - I) dx = -r``. Free period (autonomous systems only): unknowns
    ``(x0, T)``, with the phase condition ``f(x_g) . (x0 - x_g) = 0`` (the orbit starts on
    the hyperplane through the guess ``x_g`` normal to the flow there) and the column
    ``dx(T)/dT = f(x(T))`` in the Newton matrix. A backtracking line search halves the
    step while the periodicity error does not decrease.

    Parameters
    ----------
    system
        Closed-loop system; its state is ``x = [y; z]`` (model and law states).
    x_guess
        Initial guess of the orbit's state at ``tau0``.
    period
        Period (the law's, when fixed) or the guess of it (``free_period``).
    p
        Parameter vector (SI, model order).
    free_period
        Solve for the period too (autonomous systems).
    tau0
        Phase: the time at which the orbit starts.
    options
        Integration and Newton settings.
    trajectory_step
        Output step of the returned trajectory (default ``T/200``).
    with_trajectory
        Integrate and return the orbit's trajectory.

    Returns
    -------
    PeriodicOrbit
        Never raises on non-convergence: ``status`` says why it stopped, and the last
        iterate, its error and (if the integration succeeded) its multipliers are kept.

    Raises
    ------
    ValueError
        For ``free_period`` with a time-dependent right-hand side, or bad arguments.
    """
    o = options or PeriodicOptions()
    x = np.asarray(x_guess, float).ravel().copy()
    run = _Shooting.start(system, x, np.asarray(p, float), free_period, tau0, o)
    T = float(period)
    try:
        xf, M = run.sensitivities(x, T)
    except SimulationError as exc:
        return run.result(x, T, [math.inf], 0, ("integrator_failure", str(exc)), None, with_trajectory)
    history = [_error(xf, x)]
    it = 0
    while True:
        err = history[-1]
        stop = _stop_reason(err, it, o)
        if stop is not None:
            break
        step = run.newton_step(x, T, xf, M)
        if step is None:
            stop = "singular", f"singular Newton matrix at step {it} (error {err:.2e})"
            break
        accepted = run.line_search(x, T, step, err)
        if accepted is None:
            stop = "stalled", f"no step fraction >= {o.min_step:g} reduced the error {err:.2e}"
            break
        x, T = accepted
        it += 1
        try:
            xf, M = run.sensitivities(x, T)
        except SimulationError as exc:
            stop, M = ("integrator_failure", str(exc)), None
            history.append(math.inf)
            break
        history.append(_error(xf, x))
    assert stop is not None
    return run.result(x, T, history, it, stop, M, with_trajectory, trajectory_step)


def _stop_reason(err: float, it: int, o: PeriodicOptions) -> tuple[str, str] | None:
    """``(status, message)`` when Newton stops at error ``err`` after ``it`` steps."""
    if err <= o.tol:
        return "converged", f"periodicity error {err:.2e} <= tol {o.tol:g}"
    if it >= o.max_iter:
        return "max_iterations", f"periodicity error {err:.2e} > tol {o.tol:g} after {it} steps"
    return None


@dataclass
class _Shooting:
    """What the steps of one Newton shooting run of :func:`find_periodic_orbit` share:
    the flow map, the phase condition of a free period and the timings."""

    system: System
    p: np.ndarray
    tau0: float
    options: PeriodicOptions
    free_period: bool
    autonomous: bool
    flow: FlowMap
    x_ref: np.ndarray
    f_ref: np.ndarray | None
    t_start: float
    timings: dict[str, Any]

    @classmethod
    def start(
        cls, system: System, x: np.ndarray, p: np.ndarray, free_period: bool, tau0: float, o: PeriodicOptions
    ) -> _Shooting:
        autonomous = is_autonomous(system)
        if free_period and not autonomous:
            raise ValueError(
                "free_period needs an autonomous system (the law depends on time: its period is fixed)"
            )
        return cls(
            system=system,
            p=p,
            tau0=tau0,
            options=o,
            free_period=free_period,
            autonomous=autonomous,
            flow=FlowMap(system, o),
            x_ref=x.copy(),
            f_ref=system.evaluate_rhs(tau0, x, p) if free_period else None,
            t_start=_time.perf_counter(),
            timings={"monodromy": []},
        )

    def sensitivities(self, x: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
        """``x(tau0 + T)`` and the monodromy, timed."""
        t = _time.perf_counter()
        out = self.flow.with_jacobian(x, self.p, T, self.tau0)
        self.timings["monodromy"].append(_time.perf_counter() - t)
        return out

    def newton_step(self, x: np.ndarray, T: float, xf: np.ndarray, M: np.ndarray) -> np.ndarray | None:
        """The Newton correction of ``x`` (and of ``T`` when free, last entry); ``None``
        when the Newton matrix is singular."""
        n = x.size
        A = M - np.eye(n)
        r = xf - x
        if self.free_period:
            assert self.f_ref is not None
            fT = self.system.evaluate_rhs(self.tau0 + T, xf, self.p)
            A = np.block([[A, fT[:, None]], [self.f_ref[None, :], np.zeros((1, 1))]])
            r = np.append(r, self.f_ref @ (x - self.x_ref))
        try:
            if self.autonomous and not self.free_period:
                # M - I is singular along the flow (trivial multiplier): minimum-norm step
                step = np.linalg.lstsq(A, -r, rcond=None)[0]
            else:
                step = np.linalg.solve(A, -r)
        except np.linalg.LinAlgError:
            return None
        return step if np.all(np.isfinite(step)) else None

    def line_search(
        self, x: np.ndarray, T: float, step: np.ndarray, err: float
    ) -> tuple[np.ndarray, float] | None:
        """The first of the step fractions 1, 1/2, ... (down to ``min_step``) that
        reduces the periodicity error ``err``: ``(x, T)`` there, or ``None``."""
        n = x.size
        a = 1.0
        while a >= self.options.min_step:
            xn = x + a * step[:n]
            Tn = T + a * step[n] if self.free_period else T
            try:
                en = _error(self.flow(xn, self.p, Tn, self.tau0), xn)
            except SimulationError:
                en = math.inf
            if en < err:
                return xn, Tn
            a *= 0.5
        return None

    def result(
        self,
        x: np.ndarray,
        T: float,
        history: list[float],
        iterations: int,
        stop: tuple[str, str],
        M: np.ndarray | None,
        with_trajectory: bool,
        trajectory_step: float | None = None,
    ) -> PeriodicOrbit:
        """The orbit at the last iterate: multipliers from ``M``, the trajectory if asked
        for and the integration did not fail."""
        status, message = stop
        floq = None if M is None else floquet_from_monodromy(M, T, autonomous=self.autonomous)
        traj = None
        if with_trajectory and status != "integrator_failure":
            traj = self.flow.trajectory(x, self.p, T, self.tau0, trajectory_step)
        self.timings["total"] = _time.perf_counter() - self.t_start
        return PeriodicOrbit(
            x0=x,
            period=T,
            tau0=self.tau0,
            error=history[-1],
            initial_error=history[0],
            iterations=iterations,
            status=status,
            message=message,
            floquet=floq,
            trajectory=traj,
            monodromy=M,
            history=history,
            time_scale=self.system.model.reference_scales(self.p)[1],
            state_names=self.system.state_names,
            timings=self.timings,
        )


# --- problem files ---------------------------------------------------------------------


@dataclass(frozen=True)
class PeriodicSettings:
    """A problem's ``[periodic_orbit]`` section.

    Attributes
    ----------
    period
        Period in tau; ``None``: the law's (:meth:`~laksa_ocp.laws.base.ControlLaw.period`).
    free_period
        Solve for the period (autonomous systems); ``period`` is then the guess.
    tau0
        Start time of the orbit (tau).
    step
        Output step of the orbit's trajectory (tau); ``None``: ``T/200``.
    options
        Integration and Newton settings.
    """

    period: float | None = option(None, read=False)
    free_period: bool = False
    tau0: float = option(0.0, key="start", unit="time")
    step: float | None = option(None, unit="time", positive=True, minimum=0.0)
    options: PeriodicOptions = option(read=False, default_factory=PeriodicOptions)


def problem_periodic_orbit(
    problem,
    *,
    guess: np.ndarray | None = None,
    period: float | None = None,
    free_period: bool | None = None,
    options: PeriodicOptions | None = None,
    with_trajectory: bool = True,
) -> PeriodicOrbit:
    """:func:`find_periodic_orbit` for a :class:`~laksa_ocp.problems.Problem`.

    The guess is the problem's initial state, the settings its ``[periodic_orbit]``
    section (defaults if it has none), the period the section's or else the law's.
    Arguments override them.

    Raises
    ------
    ProblemError
        If no period is given and the law is not periodic.
    """
    s: PeriodicSettings = getattr(problem, "periodic", None) or PeriodicSettings()
    T = period if period is not None else s.period
    if T is None:
        T = problem.law.period(problem.model, problem.p)
    if T is None:
        raise ProblemError(
            'no period: give [periodic_orbit] period = { value = ..., unit = "tau" } '
            "or use a law that is periodic in time",
            file=problem.file,
            key="periodic_orbit.period",
        )
    x0 = problem.initial_state() if guess is None else np.asarray(guess, float)
    return find_periodic_orbit(
        problem.system,
        x0,
        float(T),
        problem.p,
        s.free_period if free_period is None else free_period,
        tau0=s.tau0,
        options=options or s.options,
        trajectory_step=s.step,
        with_trajectory=with_trajectory,
    )
