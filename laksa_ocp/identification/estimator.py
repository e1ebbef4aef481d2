"""The identification driver: checks the request, solves the growing-horizon sequence of
collocation problems with IPOPT and computes the uncertainty of the result."""

from __future__ import annotations

import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..exceptions import ConvergenceError, ParameterError
from ..flight_data import FlightData, read_flight_csv
from ..model import Model
from ..parameters import ParameterSet
from ..trim import trim
from .identifiability import uncertainty
from .measurements import Measurements, measurements, recorded_controls, signal_units
from .options import IdentificationOptions
from .replay import Replay
from .result import IdentificationResult, SignalFit, Stage
from .sensitivity import residual_sensitivity
from .transcription import OutputErrorTranscription

#: IPOPT statuses accepted as converged
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def _free_parameters(
    parameters: ParameterSet,
    free: Sequence[str],
    start: Mapping[str, float] | None,
    bounds: Mapping[str, tuple[float, float]] | None,
    relative_bound: float,
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray]:
    specs = {s.name: s for s in parameters.specs}
    names = list(parameters)
    if not free:
        raise ParameterError("give at least one free parameter", key="free")
    for n in free:
        if n not in specs:
            raise ParameterError(f"unknown parameter; allowed: {', '.join(names)}", key=n)
    dup = {n for n in free if list(free).count(n) > 1}
    if dup:
        raise ParameterError("parameter listed twice in free", key=sorted(dup)[0])
    start = dict(start or {})
    bounds = dict(bounds or {})
    for k in list(start) + list(bounds):
        if k not in free:
            raise ParameterError(
                f"start or bounds given for a parameter that is not free ({', '.join(free)})", key=k
            )
    theta0 = np.array([specs[n].check(start.get(n, parameters[n])) for n in free])
    lo, hi = np.empty(len(free)), np.empty(len(free))
    for j, n in enumerate(free):
        s = specs[n]
        width = relative_bound * (abs(theta0[j]) if theta0[j] != 0 else 1.0)
        a, b = bounds.get(n, (theta0[j] - width, theta0[j] + width))
        a, b = max(float(a), s.minimum), min(float(b), s.maximum)
        if s.positive and a <= s.minimum:
            a = s.minimum + 1e-9 * max(1.0, abs(theta0[j]))
        if not (a <= theta0[j] <= b):
            raise ParameterError(
                f"start {theta0[j]:g} {s.unit} outside its bounds [{a:g}, {b:g}] {s.unit}", key=n
            )
        lo[j], hi[j] = a, b
    return [names.index(n) for n in free], theta0, lo, hi


def initial_state_guess(model: Model, p: np.ndarray, controls0: np.ndarray) -> tuple[np.ndarray, str]:
    """An equilibrium near the first recorded controls, as the initial-state guess.

    The trim at the model's nominal controls is continued in five steps to the recorded
    values (rates zero); if that fails, the nominal trim, else the model's trim guess.
    """
    values = {c.name: float(controls0[i]) for i, c in enumerate(model.controls) if c.derivative_of is None}
    nominal = {k: float(model.nominal_controls.get(k, v)) for k, v in values.items()}

    def u_at(s: float) -> np.ndarray:
        return model.control_vector({k: nominal[k] + s * (values[k] - nominal[k]) for k in values}, p)

    guess = np.asarray(model.trim_guess, float) if model.trim_guess else None
    try:
        y = trim(model, p, u_at(0.0), guess).y
    except ConvergenceError:
        return (guess if guess is not None else np.zeros(model.n_states)), "the model's trim guess"
    how = "equilibrium at the nominal controls"
    try:
        for s in np.linspace(0.2, 1.0, 5):
            y = trim(model, p, u_at(s), y).y
        how = "equilibrium at the first recorded controls"
    except ConvergenceError:
        pass
    return y, how


def _hessian_attempts(opts: IdentificationOptions, n_win: int) -> list[tuple[str, int]]:
    """``(hessian, max_iter)`` of each solve tried on window ``n_win`` (the next one
    only when the previous did not converge, from the same start)."""
    if opts.hessian != "exact-first":
        return [(opts.hessian, opts.max_iter)]
    if n_win > 0:
        return [("gauss-newton", opts.max_iter)]
    return [("exact", min(opts.exact_max_iter, opts.max_iter)), ("gauss-newton", opts.max_iter)]


def _windows(time: np.ndarray, q: int, options: IdentificationOptions) -> list[int]:
    """Last sample index of each growing-horizon window (a multiple of ``q``, the last
    one the whole record)."""
    n_last = time.size - 1
    if options.initial_window is None:
        return [n_last]
    out = []
    span = options.initial_window
    while True:
        k = int(np.searchsorted(time, time[0] + span + 1e-9 * max(span, 1.0), side="right")) - 1
        k = max(q, (k // q) * q)
        if k >= n_last or time[0] + span >= time[-1]:
            break
        if not out or k > out[-1]:
            out.append(k)
        span *= options.window_growth
    out.append(n_last)
    return out


def _state_guess(
    tr: OutputErrorTranscription,
    replay: Replay,
    theta: np.ndarray,
    y_start: np.ndarray,
    Z_known: np.ndarray | None,
) -> tuple[np.ndarray, int]:
    """Collocation columns: ``Z_known`` (a previous window's solution, up to one of
    ``tr``'s mesh points), then a replay of the recorded controls from its last state,
    held at the last state reached where the replay stops."""
    i0 = 0 if Z_known is None else (Z_known.shape[1] - 1) // tr.degree
    Zr, done = replay.run(tr.parameters(theta), y_start, tr.mesh[i0:], tr.time, tr.controls)
    n_missing = tr.n_cols - (i0 * tr.degree + Zr.shape[1])
    parts = ([] if Z_known is None else [Z_known[:, :-1]]) + [Zr, np.repeat(Zr[:, -1:], n_missing, axis=1)]
    return np.hstack(parts), done


def identify(
    model: Model,
    parameters: ParameterSet,
    data: FlightData | str | Path,
    free: Sequence[str],
    signals: Sequence[str],
    *,
    noise: Mapping[str, float | str] | None = None,
    start: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    initial_state: np.ndarray | None = None,
    fixed_controls: Mapping[str, float] | None = None,
    options: IdentificationOptions | None = None,
    label: str = "",
) -> IdentificationResult:
    """Estimate free parameters (and the initial state) from measured signals.

    Output-error least squares: the model is flown with the recorded controls and the
    weighted misfit of the measured signals is minimised over the free parameters and
    the initial state, with the dynamics enforced by Radau collocation on the data's
    sample grid (see :mod:`laksa_ocp.identification.transcription`), solved by IPOPT on
    a growing horizon.

    Parameters
    ----------
    model, parameters
        The model and a full parameter set: the fixed parameters keep its values, the
        free ones start from them unless ``start`` says otherwise.
    data
        Flight data, or the path of a flight-data CSV (:mod:`laksa_ocp.flight_data`).
    free
        Names of the free parameters, e.g. ``["aero.Clbeta", "aero.Cnr"]``.
    signals
        Measured signals: states, outputs or output components (``"euler_angles[1]"``).
    noise
        Stated noise standard deviation per signal (or vector signal): SI number,
        ``"2%"`` or ``"0.5 deg"``; default by quantity
        (:data:`laksa_ocp.identification.measurements.DEFAULT_NOISE`).
    start
        Start values (SI) of some free parameters.
    bounds
        ``(lower, upper)`` (SI) of some free parameters.
    initial_state
        Guess of the initial state (model order, dimensionless); default an equilibrium
        at the start parameters and the first recorded controls.
    fixed_controls
        Constant values (SI) of controls the data do not record.
    options
        :class:`IdentificationOptions`.
    label
        Name of the problem, for reports.

    Returns
    -------
    IdentificationResult
        Never raises on a failed solve: check ``success``; the last iterate is kept.

    Raises
    ------
    ParameterError
        Bad request: unknown parameter or signal, missing data column, start outside
        its bounds, ...
    """
    t_start = _time.process_time()
    request = _request(
        model,
        parameters,
        data,
        free,
        signals,
        noise,
        start,
        bounds,
        initial_state,
        fixed_controls,
        options,
        label,
    )
    opts, data, meas = request.opts, request.data, request.measurements
    kernel = None
    if opts.compile:
        from ..ocp.native import compile_function

        kernel = compile_function
    prior_w = None if opts.prior is None else np.full(len(request.free), 1.0 / opts.prior)
    # the guesses need no precision: looser tolerances than the final check
    q = opts.samples_per_mesh_interval(data.time)
    points = OutputErrorTranscription.radau_points(opts.degree)
    guess_replay = Replay(model, points, q, rtol=opts.rtol, atol=opts.atol)
    replay = Replay(model, points[-1:], q, rtol=opts.check_rtol, atol=opts.check_atol)
    kernels: dict[str, ca.Function] = {}
    theta, Z, w = request.theta0.copy(), None, None
    stages: list[Stage] = []
    tr = None
    windows = _windows(data.time, q, opts)
    for n_win, k_end in enumerate(windows):
        sub = slice(0, k_end + 1)
        tr = OutputErrorTranscription(
            model,
            request.p_start,
            request.idx,
            request.scale,
            data.time[sub],
            request.controls[sub],
            Measurements(meas.refs, meas.values[sub], meas.sigma[sub], meas.noise),
            samples_per_interval=q,
            degree=opts.degree,
            prior_weight=prior_w,
            prior_center=request.theta0 / request.scale,
            kernel=kernel,
            kernels=kernels,
        )
        t0 = _time.process_time()
        Z, done = _state_guess(tr, guess_replay, theta, request.y0 if Z is None else Z[:, -1], Z)
        guess = _WindowStart(tr.pack(theta, Z), done, _time.process_time() - t0)
        w = _solve_window(tr, request, guess, n_win, n_win == len(windows) - 1, stages)
        theta, Z = tr.split(w)
        if not np.all(np.isfinite(w)):
            break
    assert tr is not None and w is not None
    return _result(request, tr, w, replay, stages, t_start)


@dataclass(frozen=True)
class _Request:
    """What :func:`identify` was asked and worked out before the first solve."""

    model: Model
    parameters: ParameterSet
    data: FlightData
    free: list[str]
    idx: list[int]
    theta0: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    scale: np.ndarray
    p_start: np.ndarray
    measurements: Measurements
    controls: np.ndarray
    origin: dict[str, str]
    y0: np.ndarray
    y0_how: str
    opts: IdentificationOptions
    label: str


def _request(
    model: Model,
    parameters: ParameterSet,
    data: FlightData | str | Path,
    free: Sequence[str],
    signals: Sequence[str],
    noise: Mapping[str, float | str] | None,
    start: Mapping[str, float] | None,
    bounds: Mapping[str, tuple[float, float]] | None,
    initial_state: np.ndarray | None,
    fixed_controls: Mapping[str, float] | None,
    options: IdentificationOptions | None,
    label: str,
) -> _Request:
    """The checked request of :func:`identify` (its arguments, in its order)."""
    opts = options or IdentificationOptions()
    if not isinstance(data, FlightData):
        data = read_flight_csv(data, signal_units(model))
    free = list(free)
    idx, theta0, lo, hi = _free_parameters(parameters, free, start, bounds, opts.relative_bound)
    try:
        meas = measurements(model, data, signals, noise)
    except (KeyError, ValueError) as exc:
        if isinstance(exc, ParameterError):
            raise
        key = "noise" if "noise" in str(exc) else "signals"
        raise ParameterError(str(exc).strip("\"'"), file=data.source or None, key=key) from None
    try:
        U, origin = recorded_controls(model, data, fixed_controls)
    except KeyError as exc:
        raise ParameterError(str(exc).strip("\"'"), key="fixed_controls") from None
    p_start = parameters.vector()
    p_start[idx] = theta0  # the free parameters' values in the set are never used
    scale = np.where(theta0 != 0, np.abs(theta0), 1.0)
    if initial_state is None:
        y0, y0_how = initial_state_guess(model, p_start, U[0])
    else:
        y0 = np.asarray(initial_state, float).ravel()
        if y0.size != model.n_states:
            raise ParameterError(
                f"initial_state has {y0.size} entries; the model has {model.n_states} states"
            )
        y0_how = "given"
    return _Request(
        model,
        parameters,
        data,
        free,
        idx,
        theta0,
        lo,
        hi,
        scale,
        p_start,
        meas,
        U,
        origin,
        y0,
        y0_how,
        opts,
        label,
    )


@dataclass(frozen=True)
class _WindowStart:
    """The start of one window's solve: NLP vector, replayed intervals, CPU of the guess."""

    w: np.ndarray
    replay_intervals: int
    guess_cpu: float


def _solve_window(
    tr: OutputErrorTranscription,
    request: _Request,
    start: _WindowStart,
    n_win: int,
    last: bool,
    stages: list[Stage],
) -> np.ndarray:
    """Solve window ``n_win`` from ``start`` (a second Hessian choice from the same start
    where the first does not converge); each solve's :class:`Stage` is appended to
    ``stages``; returns the last iterate."""
    opts = request.opts
    lbx = np.full(tr.n_w, -np.inf)
    ubx = np.full(tr.n_w, np.inf)
    lbx[: tr.nf], ubx[: tr.nf] = request.lo / request.scale, request.hi / request.scale
    guess_cpu = start.guess_cpu
    for hessian, max_iter in _hessian_attempts(opts, n_win):
        t1 = _time.process_time()
        fns = tr.nlp_functions(hessian)
        solver = ca.nlpsol(
            "identification",
            "ipopt",
            fns["nlp"],
            {
                "jac_g": fns["jac_g"],
                "hess_lag": fns["hess_lag"],
                "print_time": False,
                "ipopt.print_level": opts.print_level,
                "ipopt.tol": opts.tol if last else opts.window_tol,
                "ipopt.max_iter": max_iter,
                "ipopt.sb": "yes",
            },
        )
        t2 = _time.process_time()
        sol = solver(x0=start.w, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
        t3 = _time.process_time()
        st = solver.stats()
        stages.append(
            Stage(
                duration=float(tr.time[-1] - tr.time[0]),
                samples=int(tr.time.size),
                intervals=int(tr.M),
                status=str(st["return_status"]),
                iterations=int(st["iter_count"]),
                objective=float(sol["f"]),
                replay_intervals=int(start.replay_intervals),
                cpu={
                    "guess": guess_cpu,
                    "build": t2 - t1,
                    "solve": t3 - t2,
                    "hessian": float(st.get("t_proc_nlp_hess_l", 0.0)),
                    "jacobian": float(st.get("t_proc_nlp_jac_g", 0.0)),
                },
                hessian=hessian,
            )
        )
        guess_cpu = 0.0  # a second attempt has no guess of its own
        if st["return_status"] in CONVERGED:
            break
    return np.asarray(sol["x"]).ravel()


def _result(
    request: _Request,
    tr: OutputErrorTranscription,
    w: np.ndarray,
    replay: Replay,
    stages: list[Stage],
    t_start: float,
) -> IdentificationResult:
    theta, Z = tr.split(w)
    success = stages[-1].status in CONVERGED and tr.time[-1] >= request.data.time[-1]
    message = (
        stages[-1].status
        if tr.time[-1] >= request.data.time[-1]
        else (f"stopped at the window ending {tr.time[-1]:g} s: {stages[-1].status}")
    )
    wm = ca.MX.sym("w", tr.n_w)
    t0 = _time.process_time()
    pred = np.asarray(ca.Function("pred", [wm], [tr.predictions(wm)])(w)).T  # (n, n_sig)
    p_est = tr.parameters(theta)
    Ys = tr.sample_states(w)
    fits = []
    for j, ref in enumerate(tr.measured.refs):
        fits.append(
            SignalFit(
                ref.name,
                ref.unit,
                tr.time,
                tr.measured.values[:, j],
                pred[:, j],
                tr.measured.sigma[:, j],
                tr.measured.noise[ref.name],
            )
        )
    unc = None
    note = ""
    t1 = _time.process_time()
    if np.all(np.isfinite(w)):
        S = residual_sensitivity(tr, w)
        unc = uncertainty(
            S,
            tr.nf,
            theta,
            request.scale,
            threshold=request.opts.threshold,
            rank_tolerance=request.opts.rank_tolerance,
        )
    else:
        note = "the last iterate is not finite: no uncertainty computed"
    # re-integration check: each mesh interval flown by CVODES from the fitted state
    t2 = _time.process_time()
    mismatch = _interval_mismatch(tr, replay, p_est, w)
    timings = {"predictions": t1 - t0, "uncertainty": t2 - t1, "check": _time.process_time() - t2}
    weighted = [f.normalized_residuals() for f in fits]
    n_obs = tr.measured.n_observed
    chi2 = float(sum(np.nansum(r**2) for r in weighted))
    dof = max(n_obs - tr.nf - tr.nx, 1)
    return IdentificationResult(
        label=request.label,
        model=request.model.name,
        names=request.free,
        units=[request.parameters.specs[i].unit for i in request.idx],
        estimate=theta,
        start=request.theta0,
        lower=request.lo,
        upper=request.hi,
        uncertainty=unc,
        fits=fits,
        time=tr.time.copy(),
        states=Ys,
        state_names=request.model.state_names,
        initial_state=Ys[0].copy(),
        initial_state_guess=(request.y0, request.y0_how),
        control_origin=request.origin,
        parameters=request.parameters.replace(
            dict(zip(request.free, theta.tolist(), strict=True)),
            source=f"identified from {request.data.source or 'flight data'}",
        ),
        base_source=request.parameters.source or "",
        data_source=request.data.source,
        success=success,
        message=message + (f"; {note}" if note else ""),
        stages=stages,
        chi2=chi2,
        degrees_of_freedom=dof,
        interval_mismatch=mismatch,
        options=request.opts,
        cpu_time=_time.process_time() - t_start,
        timings=timings,
    )


def _interval_mismatch(tr: OutputErrorTranscription, replay: Replay, p: np.ndarray, w: np.ndarray) -> float:
    """Largest difference (infinity norm, dimensionless state) between a mesh state and
    the CVODES flight of the previous interval from its mesh state."""
    Ys = tr.sample_states(w)
    worst = 0.0
    for a, b in zip(tr.mesh[:-1], tr.mesh[1:], strict=True):
        end = replay.interval(p, Ys[a], tr.time[a : b + 1], tr.controls[a : b + 1])
        if end is None:
            return math.inf
        worst = max(worst, float(np.abs(end[:, -1] - Ys[b]).max()))
    return worst
