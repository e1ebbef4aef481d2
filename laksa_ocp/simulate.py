"""Time integration of a closed-loop system with CasADi's SUNDIALS integrators.

The integration advances in chunks of output points; between chunks the state is
checked, so the run stops with a clear status on a non-finite state, on ground contact
(model output ``altitude`` <= 0), on an integrator failure, when the step collapses
below ``collapse_step`` or when the wall-clock budget is spent, and the trajectory computed so
far is kept. Its ``warnings`` list physically impossible findings along the way
(compressive lines..., see :mod:`laksa_ocp.physical`).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .checks import ArgumentError
from .physical import physical_warnings
from .quantities import quantity
from .results import Trajectory
from .system import System

INTEGRATORS = ("cvodes", "idas")

#: SUNDIALS failures meaning the step could not be kept above the minimum step
_STEP_FAILURES = ("CV_ERR_FAILURE", "CV_CONV_FAILURE", "IDA_ERR_FAIL", "IDA_CONV_FAIL")


@dataclass(frozen=True)
class SimulationOptions:
    """Integrator settings.

    Attributes
    ----------
    method
        ``"cvodes"`` (BDF, default) or ``"idas"``.
    rtol, atol
        Relative and absolute tolerances.
    max_steps
        Maximum internal steps between two output points (the bundled simulations take
        far fewer; a step that collapses runs into it within seconds).
    min_step
        Smallest internal step (dimensionless tau) of the integration proper; 0: the
        integrator's own choice (any positive value changes CVODES' initial step, and so
        the last digits of every result).
    collapse_step
        Smallest internal step when a chunk that failed is redone output interval by
        output interval: a step that collapses below it (a singular configuration, e.g.
        a kite without wind falling onto its lines) stops the integration with status
        ``"step_collapse"`` instead of crawling on for hours. The kinks of piecewise
        laws take steps down to ~5e-11 (KiteFlex steering at its eta kinks), hence
        1e-12; the integrator's time restarts at every output chunk, so round-off
        (~1e-16 of it) stays far below.
    max_wall_time
        Wall-clock budget [s] of the whole integration (``None``: none); checked between
        output chunks, so the run may overshoot it by one chunk.
    chunk
        Output points per integrator call (events are checked between calls).
    stop_on_ground
        Stop when the output ``altitude`` (if the model has it) becomes <= 0.
    linear_multistep
        ``"bdf"`` (stiff) or ``"adams"`` (CVODES only).
    linear_solver
        CasADi linear solver of the Newton iterations. ``"csparse"`` (sparse LU) keeps
        exact zeros exact, so a symmetric motion stays exactly symmetric; CasADi's
        default ``"qr"`` mixes round-off into them, which an unstable lateral mode then
        amplifies.
    """

    method: str = "cvodes"
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = 20_000
    min_step: float = 0.0
    collapse_step: float = 1e-12
    max_wall_time: float | None = None
    chunk: int = 500
    stop_on_ground: bool = True
    linear_multistep: str = "bdf"
    linear_solver: str = "csparse"

    def __post_init__(self) -> None:
        if self.method not in INTEGRATORS:
            raise ArgumentError("method", f"must be one of {INTEGRATORS}, got {self.method!r}")
        if not (0 < self.rtol < 1 and 0 < self.atol < 1):  # NaN fails too
            raise ArgumentError("rtol, atol", f"must be in (0, 1), got {self.rtol!r}, {self.atol!r}")
        if self.chunk < 1:
            raise ArgumentError("chunk", f"must be >= 1, got {self.chunk!r}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ArgumentError("max_steps", f"must be an integer >= 1, got {self.max_steps!r}")
        for name in ("min_step", "collapse_step"):
            if not 0 <= getattr(self, name) < 1:
                raise ArgumentError(name, f"must be in [0, 1), got {getattr(self, name)!r}")
        if self.max_wall_time is not None and not self.max_wall_time > 0:
            raise ArgumentError("max_wall_time", f"must be > 0 s (or None), got {self.max_wall_time!r}")


class _ChunkIntegrators:
    """Integrators over relative output grids, cached by grid shape."""

    def __init__(self, system: System, options: SimulationOptions):
        self.options = options
        n_p = system.model.n_parameters
        x = ca.SX.sym("x", system.n_states)
        pp = ca.SX.sym("pp", n_p + 1)
        tl = ca.SX.sym("t")
        f = system.rhs(pp[n_p] + tl, x, pp[:n_p])
        self.dae = {"x": x, "p": pp, "t": tl, "ode": f}
        self.cache: dict[tuple, ca.Function] = {}

    def get(self, rel_grid: np.ndarray, guarded: bool = False) -> ca.Function:
        """The integrator over ``rel_grid``; ``guarded``: with the collapse guard
        (``collapse_step`` as the minimum step)."""
        key = (guarded, *np.round(rel_grid, 12))
        if key not in self.cache:
            o = self.options
            opts = {
                "abstol": o.atol,
                "reltol": o.rtol,
                "max_num_steps": o.max_steps,
                "print_stats": False,
                "linear_solver": o.linear_solver,
            }
            step = o.collapse_step if guarded else o.min_step
            if step > 0:
                opts["min_step_size"] = step
            if o.method == "cvodes":
                opts["linear_multistep_method"] = o.linear_multistep
            self.cache[key] = ca.integrator("sim", o.method, self.dae, 0.0, list(rel_grid), opts)
        return self.cache[key]


def simulate(
    system: System,
    p: np.ndarray,
    x0: np.ndarray,
    tau: np.ndarray,
    options: SimulationOptions | None = None,
    *,
    progress: Callable[[float], None] | None = None,
    meta: dict | None = None,
) -> Trajectory:
    """Integrate ``system`` from ``x0`` over the dimensionless output grid ``tau``.

    Parameters
    ----------
    system
        Closed-loop system.
    p
        Parameter vector (SI, model order).
    x0
        Initial closed-loop state (LAKSA order and scaling) at ``tau[0]``.
    tau
        Increasing output times (dimensionless), ``tau[0]`` is the initial time.
    options
        Integrator settings.
    progress
        Called with the fraction done after each chunk.
    meta
        Extra metadata stored in the trajectory.

    Returns
    -------
    Trajectory
        With ``status`` ``"completed"`` or the reason it stopped early; the signals
        cover the part computed.
    """
    options = options or SimulationOptions()
    tau = np.asarray(tau, dtype=float)
    x0 = np.asarray(x0, dtype=float).ravel()
    p = np.asarray(p, dtype=float).ravel()
    if tau.ndim != 1 or len(tau) < 2 or np.any(np.diff(tau) <= 0):
        raise ArgumentError("tau", "expected an increasing 1-D grid with at least two points")
    if x0.size != system.n_states:
        raise ArgumentError("x0", f"{x0.size} entries, the system has {system.n_states} states")
    if not np.all(np.isfinite(x0)):
        raise ArgumentError("x0", "not finite")
    chunks = _ChunkIntegrators(system, options)
    has_altitude = options.stop_on_ground and "altitude" in system.model.output_names
    alt_index = system.model.output_names.index("altitude") if has_altitude else -1

    X = [x0]
    status, message = "completed", f"integrated to tau = {tau[-1]:g}"
    k = 0
    step_by_step = False  # after a failed chunk, redo it one output interval at a time, guarded
    t_start = _time.perf_counter()
    while k < len(tau) - 1:
        end = min(k + (1 if step_by_step else options.chunk), len(tau) - 1)
        rel = tau[k + 1 : end + 1] - tau[k]
        F = chunks.get(rel, guarded=step_by_step)
        try:
            res = F(x0=X[-1], p=np.append(p, tau[k]))
        except RuntimeError as exc:
            if "KeyboardInterrupt" in str(exc):  # Ctrl-C inside the integrator: not a failure
                raise KeyboardInterrupt from None
            if not step_by_step and end > k + 1:
                step_by_step = True
                continue
            text = str(exc).strip()
            last = text.splitlines()[-1] if text else "unknown error"
            message = f"{options.method} failed between tau = {tau[k]:g} and {tau[end]:g}: {last}"
            status = "integrator_failure"
            if any(flag in text for flag in _STEP_FAILURES):
                status = "step_collapse"
                message += f" (the step fell below {options.collapse_step:g}: a singular configuration?)"
            break
        xs = np.asarray(res["xf"]).T  # (m, nx)
        stop_at = None
        bad = ~np.all(np.isfinite(xs), axis=1)
        if bad.any():
            stop_at = int(np.argmax(bad))
            status, message = "non_finite", f"state became non-finite at tau = {tau[k + 1 + stop_at]:g}"
        if has_altitude:
            m = xs.shape[0] if stop_at is None else stop_at
            if m > 0:
                P = np.tile(p, (m, 1)).T
                alt = np.asarray(system.outputs.map(m)(tau[k + 1 : k + 1 + m], xs[:m].T, P)[alt_index])
                low = np.nonzero(alt.ravel() <= 0)[0]
                if low.size:
                    stop_at = int(low[0]) + 1  # keep the first point at or below ground
                    status = "ground_contact"
                    message = f"ground contact (altitude <= 0) at tau = {tau[k + stop_at]:g}"
        if stop_at is not None:
            X.extend(xs[:stop_at])
            break
        X.extend(xs)
        k = end
        if progress is not None:
            progress((tau[k] - tau[0]) / (tau[-1] - tau[0]))
        budget = options.max_wall_time
        if budget is not None and k < len(tau) - 1 and _time.perf_counter() - t_start > budget:
            status = "time_limit"
            message = f"stopped at tau = {tau[k]:g}: the wall-clock budget of {budget:g} s was spent"
            break
    wall = _time.perf_counter() - t_start
    Y = np.vstack(X)
    taus = tau[: len(Y)]
    info = {"integrator": options.method, "rtol": options.rtol, "atol": options.atol, "wall_time_s": wall}
    info.update(meta or {})
    return trajectory_from_states(system, p, taus, Y, status=status, message=message, meta=info)


def trajectory_from_states(
    system: System,
    p: np.ndarray,
    tau: np.ndarray,
    Y: np.ndarray,
    *,
    status: str = "completed",
    message: str = "",
    meta: dict | None = None,
) -> Trajectory:
    """Build a :class:`Trajectory` with SI signals from closed-loop states."""
    model = system.model
    nt = len(tau)
    P = np.tile(p, (nt, 1)).T
    U = np.asarray(system.controls.map(nt)(tau, Y.T, P)).T.reshape(nt, -1)
    outs = system.outputs.map(nt)(tau, Y.T, P)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    signals: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    desc: dict[str, str] = {}
    T = model.reference_scales(p)[1]
    for j, v in enumerate(model.states):
        signals[v.name] = Y[:, j] * model.si_factor(v.quantity, p)
        units[v.name], desc[v.name] = v.unit, v.description
    law_quantities = system.law.state_quantities(model)
    for j, name in enumerate(system.law.state_names):
        q = quantity(law_quantities[j])
        signals[name] = Y[:, model.n_states + j] * model.si_factor(q.name, p)
        units[name], desc[name] = q.unit, "control-law state"
    outputs_named = set(model.output_names)
    for j, v in enumerate(model.controls):
        if v.name in outputs_named:
            continue  # the output of the same name carries it
        signals[v.name] = U[:, j] * model.si_factor(v.quantity, p)
        units[v.name], desc[v.name] = v.unit, v.description
    for v, arr in zip(model.outputs, outs, strict=True):
        a = np.asarray(arr).T.reshape(nt, v.size) * model.si_factor(v.quantity, p)
        signals[v.name] = a[:, 0] if v.size == 1 else a
        units[v.name], desc[v.name] = v.unit, v.description
    outputs_si = {v.name: signals[v.name] for v in model.outputs}
    return Trajectory(
        tau=np.asarray(tau),
        y=Y,
        state_names=system.state_names,
        time_scale=T,
        signals=signals,
        units=units,
        descriptions=desc,
        status=status,
        message=message,
        meta=meta or {},
        warnings=physical_warnings(outputs_si, Y, np.asarray(tau) * T, slack=False),
    )
