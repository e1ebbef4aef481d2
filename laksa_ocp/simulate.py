"""Time integration of a closed-loop system with CasADi's SUNDIALS integrators.

The integration advances in chunks of output points; between chunks the state is
checked, so the run stops with a clear status on a non-finite state, on ground contact
(model output ``altitude`` <= 0), on an integrator failure, when the step collapses
below ``collapse_step`` or when the wall-clock budget is spent, and the trajectory computed so
far is kept. Its ``warnings`` list physically impossible findings along the way
(compressive lines..., see :mod:`laksa_ocp.physical`).
"""

from __future__ import annotations

import threading
import time as _time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .checks import ArgumentError
from .interrupts import raise_if_interrupted
from .native import BufferedCall
from .physical import physical_warnings
from .quantities import quantity
from .results import Trajectory
from .system import System, SystemKernels, scatter_table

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
        Output points per integrator call (events are checked between calls; each call
        restarts the integrator: 500-point chunks made the 15001-point KiteSurf pull-up
        three times slower than 5000-point ones once its functions were compiled).
    stop_on_ground
        Stop when the output ``altitude`` (if the model has it) becomes <= 0.
    linear_multistep
        ``"bdf"`` (stiff) or ``"adams"`` (CVODES only).
    linear_solver
        CasADi linear solver of the Newton iterations. ``"csparse"`` (sparse LU) keeps
        exact zeros exact, so a symmetric motion stays exactly symmetric; CasADi's
        default ``"qr"`` mixes round-off into them, which an unstable lateral mode then
        amplifies.
    compiled
        Right-hand side and signals as compiled C (``True``), in CasADi's interpreter
        (``False``), or as ``$LAKSA_OCP_COMPILE`` says (``None``, default: compiled);
        see :meth:`laksa_ocp.system.System.kernels`.
    """

    method: str = "cvodes"
    rtol: float = 1e-8
    atol: float = 1e-10
    max_steps: int = 20_000
    min_step: float = 0.0
    collapse_step: float = 1e-12
    max_wall_time: float | None = None
    chunk: int = 5000
    stop_on_ground: bool = True
    linear_multistep: str = "bdf"
    linear_solver: str = "csparse"
    compiled: bool | None = None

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


#: integrators kept per system kernels (building one costs about 2 ms, as much as a
#: short integration); the oldest is dropped beyond this many
_KEPT_INTEGRATORS = 32


class _ChunkIntegrators:
    """Integrators over relative output grids, cached by options and grid shape
    (parameters ``[start, 1, p]`` of the system's segment-time right-hand side); the
    cache lives with the kernels, so later simulations of the system reuse them."""

    def __init__(self, kernels: SystemKernels, options: SimulationOptions):
        self.options = options
        self.dae = kernels.dae
        self.cache: dict[tuple, BufferedCall] = kernels.integrators

    def get(self, rel_grid: np.ndarray, guarded: bool = False) -> BufferedCall:
        """The integrator over ``rel_grid``; ``guarded``: with the collapse guard
        (``collapse_step`` as the minimum step)."""
        o = self.options
        key = (o.method, o.atol, o.rtol, o.max_steps, o.linear_solver, o.linear_multistep, o.min_step)
        # per thread: a kept integrator's buffers are not shared between threads
        key += (threading.get_ident(), o.collapse_step if guarded else None, rel_grid.size)
        key += tuple(np.round(rel_grid, 12))
        if key not in self.cache:
            while len(self.cache) >= _KEPT_INTEGRATORS:
                self.cache.pop(next(iter(self.cache)))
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
            F = ca.integrator("sim", o.method, self.dae, 0.0, list(rel_grid), opts)
            self.cache[key] = BufferedCall(F, ["x0", "p"], ["xf"])
        return self.cache[key]


@dataclass(frozen=True)
class StateHistory:
    """The closed-loop states of an integration (see :func:`integrate_states`).

    Attributes
    ----------
    tau
        The output times reached (the first ``len(y)`` of the grid asked for).
    y
        One state per row, ``(len(tau), n_states)``.
    status, message
        ``"completed"`` or why the run stopped early (as :class:`Trajectory`'s).
    wall_time_s
        Wall-clock seconds of the integration.
    compiled
        Whether the right-hand side ran as compiled C.
    """

    tau: np.ndarray
    y: np.ndarray
    status: str
    message: str
    wall_time_s: float
    compiled: bool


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
        cover the part computed (:func:`integrate_states`, then every control and
        output at every point in one batched call, :func:`trajectory_from_states`).
    """
    options = options or SimulationOptions()
    run = integrate_states(system, p, x0, tau, options, progress=progress)
    info = {
        "integrator": options.method,
        "rtol": options.rtol,
        "atol": options.atol,
        "compiled": run.compiled,
        "wall_time_s": run.wall_time_s,
    }
    info.update(meta or {})
    return trajectory_from_states(
        system,
        np.asarray(p, dtype=float).ravel(),
        run.tau,
        run.y,
        status=run.status,
        message=run.message,
        meta=info,
        compiled=run.compiled,
    )


def integrate_states(
    system: System,
    p: np.ndarray,
    x0: np.ndarray,
    tau: np.ndarray,
    options: SimulationOptions | None = None,
    *,
    progress: Callable[[float], None] | None = None,
) -> StateHistory:
    """The states of :func:`simulate` alone (arguments as there): the integration
    with its checks between chunks (non-finite state, ground contact from the
    ``altitude`` output, integrator failure, step collapse, wall-clock budget), without
    the trajectory's other signals."""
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
    kernels = system.kernels(options.compiled)
    chunks = _ChunkIntegrators(kernels, options)
    has_altitude = options.stop_on_ground and kernels.altitude is not None

    X = [x0[None, :]]  # blocks of states, one per chunk
    status, message = "completed", f"integrated to tau = {tau[-1]:g}"
    k = 0
    step_by_step = False  # after a failed chunk, redo it one output interval at a time, guarded
    t_start = _time.perf_counter()
    while k < len(tau) - 1:
        end = min(k + (1 if step_by_step else options.chunk), len(tau) - 1)
        rel = tau[k + 1 : end + 1] - tau[k]
        F = chunks.get(rel, guarded=step_by_step)
        try:
            xs = F(x0=X[-1][-1], p=np.concatenate([[tau[k], 1.0], p]))["xf"].reshape(len(rel), -1)
        except RuntimeError as exc:
            raise_if_interrupted(exc)  # Ctrl-C inside the integrator: not a failure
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
        stop_at = None
        bad = ~np.all(np.isfinite(xs), axis=1)
        if bad.any():
            stop_at = int(np.argmax(bad))
            status, message = "non_finite", f"state became non-finite at tau = {tau[k + 1 + stop_at]:g}"
        if has_altitude:
            m = xs.shape[0] if stop_at is None else stop_at
            if m > 0:
                alt = kernels.altitudes(tau[k + 1 : k + 1 + m], xs[:m], p)
                low = np.nonzero(alt <= 0)[0]
                if low.size:
                    stop_at = int(low[0]) + 1  # keep the first point at or below ground
                    status = "ground_contact"
                    message = f"ground contact (altitude <= 0) at tau = {tau[k + stop_at]:g}"
        if stop_at is not None:
            X.append(xs[:stop_at])
            break
        X.append(xs)
        k = end
        if progress is not None:
            progress((tau[k] - tau[0]) / (tau[-1] - tau[0]))
        budget = options.max_wall_time
        if budget is not None and k < len(tau) - 1 and _time.perf_counter() - t_start > budget:
            status = "time_limit"
            message = f"stopped at tau = {tau[k]:g}: the wall-clock budget of {budget:g} s was spent"
            break
    wall = _time.perf_counter() - t_start
    Y = np.concatenate(X)
    return StateHistory(tau[: len(Y)], Y, status, message, wall, kernels.compiled)


def trajectory_from_states(
    system: System,
    p: np.ndarray,
    tau: np.ndarray,
    Y: np.ndarray,
    *,
    status: str = "completed",
    message: str = "",
    meta: dict | None = None,
    compiled: bool | None = None,
    table: np.ndarray | None = None,
) -> Trajectory:
    """Build a :class:`Trajectory` with SI signals from closed-loop states.

    Controls and outputs at every point come from one batched call of the system's
    signal function (``compiled`` as in :meth:`System.kernels`), unless ``table``
    (``(len(tau), n_signals)``, see :meth:`SystemKernels.signal_table`) gives them.
    Compiled, that call writes every signal in SI straight into one buffer laid out
    signal by signal (:meth:`SystemKernels.signals_into`), so each signal of the
    trajectory is a contiguous view of it: no table, transposes or scaling passes in
    NumPy (on the 15001-point KiteSurf pull-up those took as long as the signals)."""
    model = system.model
    Y = np.asarray(Y, float)
    tau = np.asarray(tau, float)
    n = len(tau)
    signals: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    desc: dict[str, str] = {}
    L, T, F = model.reference_scales(p)
    factors: dict[str, float] = {}

    def si(name: str) -> float:
        if name not in factors:
            factors[name] = quantity(name).scale(L, T, F)
        return factors[name]

    for j, v in enumerate(model.states):
        signals[v.name] = Y[:, j] * si(v.quantity)
        units[v.name], desc[v.name] = v.unit, v.description
    law_quantities = system.law.state_quantities(model)
    for j, name in enumerate(system.law.state_names):
        q = quantity(law_quantities[j])
        signals[name] = Y[:, model.n_states + j] * si(q.name)
        units[name], desc[name] = q.unit, "control-law state"
    # the signals in SI in one buffer: block b (a control, or an output of size s) holds
    # its n points as an (n, s) row-major array at n * offset_b, so each signal is a view
    blocks = [(v, 1) for v in model.controls] + [(v, v.size) for v in model.outputs]
    n_controls = model.n_controls
    sizes = np.array([s for _, s in blocks])
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    within = np.concatenate([np.arange(s) for s in sizes])
    step = np.repeat(sizes, sizes)
    base = n * np.repeat(offsets, sizes) + within
    scale = np.repeat([si(v.quantity) for v, _ in blocks], sizes)
    buffer = np.empty(n * int(sizes.sum()))
    if table is None:
        system.kernels(compiled).signals_into(tau, Y, p, buffer, base, step, scale)
    else:
        scatter_table(np.asarray(table, float), buffer, base, step, scale)
    outputs_named = set(model.output_names)
    for b, ((v, size), at) in enumerate(zip(blocks, offsets, strict=True)):
        if b < n_controls and v.name in outputs_named:
            continue  # the output of the same name carries it
        block = buffer[n * at : n * (at + size)]
        signals[v.name] = block if size == 1 else block.reshape(n, size)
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
