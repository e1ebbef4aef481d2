"""Power curves: an optimal cycle per wind speed by continuation of one parametric NLP.

The problem is first solved exactly as ``laksa-ocp optimize`` solves it
(:meth:`Problem.solve <laksa_ocp.problems.Problem.solve>`'s declared path: its own cold
start at its own wind speed, homotopy, coarse-to-fine, refinement), so the first point is
``optimize``'s optimum. That solution is then carried onto an NLP of the same grid with
the model parameters as NLP parameters (:func:`parametric_start`:
:class:`~laksa_ocp.ocp.collocation.Transcription` ``parametric=True``, one IPOPT warm
start from its nodes and multipliers at the same parameters). The cold start is not
solved on the parametric NLP itself: its expressions round differently from the numbers
folded into a non-parametric NLP, and on problems with many local optima (AP2) or long
homotopies (the crosswind cycle) round-off alone moves the path. The parametric NLP and
its IPOPT solvers are reused at every other wind speed: each point is a warm start from
its neighbour's primal and dual solution (:func:`~laksa_ocp.ocp.solve.solve` with
``multipliers``), so the build time of every point after the first is close to zero.

From the start the continuation walks up to the requested wind speeds above it and down
to those below, in steps of at most ``max_step``. A step that fails is retried from the
last converged point with half the step (which then stays the largest step of that
walk); after ``retries`` failures on the way to one requested point it is reported
failed with its status (never dropped), and the walk goes on to the next point from the
last converged one.

Two wind speeds are read off the converged points (:func:`cut_in_wind`,
:func:`rated_wind`), both among the computed points, so only as fine as their spacing:

- **cut-in**: the lowest wind speed whose optimal cycle has a positive mean power;
- **rated**: the lowest wind speed at which the problem's upper bound on the tether
  tension (``[[ocp.bounds]]`` on one of :data:`TENSION_OUTPUTS`) becomes active, i.e. the
  cycle's maximum tension reaches it within :data:`ACTIVE_BOUND_RTOL`.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..output import json_text
from .collocation import Transcription
from .layout import Guess
from .solve import OcpSolution, solve

#: the continued parameter by default
WIND = "environment.wind_speed"

#: the columns of the power-curve table, in order
COLUMNS = (
    "wind",
    "status",
    "success",
    "mean_power",
    "period",
    "max_tension",
    "max_reel_out_speed",
    "max_reel_in_speed",
    "iterations",
    "cpu_s",
    "build_s",
    "interval_error",
    "checks",
)

#: units of the table's columns (the CSV header and the JSON file name them)
UNITS = {
    "wind": "m/s",
    "mean_power": "W",
    "period": "s",
    "max_tension": "N",
    "max_reel_out_speed": "m/s",
    "max_reel_in_speed": "m/s",
    "cpu_s": "s",
    "build_s": "s",
}

#: tension outputs looked for, in this order (the ground end first)
TENSION_OUTPUTS = ("tension_ground", "tension_tether", "tension_kite")

#: a bound counts as active where the cycle's maximum comes within this fraction of it
#: (IPOPT's interior-point iterates stop a little inside an active bound: its default
#: bound_relax_factor and tolerances leave far less than 1e-3 of a kilonewton cap)
ACTIVE_BOUND_RTOL = 1e-3


@dataclass
class CurvePoint:
    """One point of a power curve.

    ``cpu_s`` is the process CPU time (user + system) of the point's solves, retries
    included; ``build_s`` the part of it spent building NLPs and solvers (zero after
    the first point when the built NLP is reused). ``tried`` lists the wind speeds of
    the steps attempted to reach it, with their statuses.
    """

    wind: float
    status: str
    success: bool
    mean_power: float = float("nan")
    period: float = float("nan")
    max_tension: float = float("nan")
    max_reel_out_speed: float = float("nan")
    max_reel_in_speed: float = float("nan")
    iterations: int = 0
    cpu_s: float = 0.0
    build_s: float = 0.0
    interval_error: float = float("nan")
    #: the solution's failed physical checks (:attr:`OcpSolution.warnings`, joined by
    #: "; "): empty when the converged point is also physically meaningful
    checks: str = ""
    tried: list[tuple[float, str]] = field(default_factory=list)
    #: each tried step's start: ``"secant"`` (predicted) or ``"last"`` (the last point)
    starts: list[str] = field(default_factory=list)
    solution: OcpSolution | None = field(default=None, repr=False)
    #: the saved solution as file contents when it was solved elsewhere (a Dask worker:
    #: :class:`~laksa_ocp.ocp.power_curve_branches.PackedSolution`), else ``None``
    packed: Any = field(default=None, repr=False)

    def row(self) -> dict[str, Any]:
        """The table row (the :data:`COLUMNS`)."""
        return {c: getattr(self, c) for c in COLUMNS}


@dataclass
class PowerCurve:
    """The points of a power curve, in increasing wind speed, and how they were got.

    ``start`` is the cold-started solve at the problem's own wind speed (the anchor of
    the continuation; listed among ``points`` only if that wind speed was asked for);
    ``resolve`` its re-solve on the parametric NLP (:func:`parametric_start`; ``None``
    when the start was given already parametric).
    """

    problem: str
    parameter: str
    points: list[CurvePoint]
    start: CurvePoint
    #: the problem's upper bound on its tension output (N), ``None`` if it has none
    tension_limit: float | None = None
    resolve: CurvePoint | None = None

    @property
    def converged(self) -> list[CurvePoint]:
        return [pt for pt in self.points if pt.success]

    @property
    def failed_checks(self) -> list[CurvePoint]:
        """Converged points whose solution fails a physical check (``checks``)."""
        return [pt for pt in self.points if pt.success and pt.checks]

    @property
    def cut_in(self) -> float | None:
        """:func:`cut_in_wind` of this curve."""
        return cut_in_wind(self.points)

    @property
    def rated(self) -> float | None:
        """:func:`rated_wind` of this curve (``None`` without a tension bound)."""
        return None if self.tension_limit is None else rated_wind(self.points, self.tension_limit)

    def table(self) -> list[dict[str, Any]]:
        return [pt.row() for pt in self.points]

    def write(
        self,
        folder: str | Path,
        *,
        plots: bool = True,
        solutions: bool = True,
        final: str | Path | None = None,
    ) -> list[Path]:
        """Write ``power_curve.csv``, ``power_curve.json``, ``power_curve.png`` and, per
        point, its solution under ``points/<wind>`` (``.failed`` when not good, see
        :meth:`~laksa_ocp.ocp.solve.OcpSolution.save`) with, in ``point.json``, its
        parameter value and the command that flies it (``final``: where ``folder``
        will end up, for that command; default ``folder``). Returns the files and
        folders written."""
        folder = Path(folder)
        final = Path(final) if final is not None else folder
        folder.mkdir(parents=True, exist_ok=True)
        written = [folder / "power_curve.csv", folder / "power_curve.json"]
        with written[0].open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow([f"{c} [{UNITS[c]}]" if c in UNITS else c for c in COLUMNS])
            for row in self.table():
                out.writerow([row[c] for c in COLUMNS])
        info = {
            "problem": self.problem,
            "parameter": self.parameter,
            "units": UNITS,
            "start": {**self.start.row(), "tried": self.start.tried},
            "parametric_resolve": None if self.resolve is None else self.resolve.row(),
            "tension_limit": self.tension_limit,
            "cut_in_wind": self.cut_in,
            "rated_wind": self.rated,
            "points": [{**pt.row(), "tried": pt.tried, "starts": pt.starts} for pt in self.points],
        }
        written[1].write_text(json_text(info))
        if plots:
            written.append(plot_power_curve(self, folder / "power_curve.png"))
        if solutions:
            for pt in self.points:
                name = point_folder_name(pt.wind)
                if pt.solution is not None:
                    where = pt.solution.save(folder / "points" / name)
                elif pt.packed is not None:
                    failed = pt.packed.name.endswith(".failed")
                    where = pt.packed.unpack(folder / "points", name + (".failed" if failed else ""))
                else:
                    continue
                law = final / "points" / where.name
                fly = {
                    "problem": self.problem,
                    "parameters": {self.parameter: pt.wind},
                    "fly": (
                        f"laksa-ocp simulate {self.problem} --law {law} --set {self.parameter}={pt.wind:g}"
                    ),
                }
                (where / "point.json").write_text(json_text(fly))
                written.append(where)
        return written


def cut_in_wind(points: Sequence[CurvePoint]) -> float | None:
    """The lowest wind speed among the converged ``points`` whose mean power is
    positive (``None``: none is). Only as fine as the points' spacing: the true cut-in
    lies between it and the converged point below it, if any."""
    good = sorted((pt for pt in points if pt.success and pt.mean_power > 0.0), key=lambda pt: pt.wind)
    return good[0].wind if good else None


def rated_wind(points: Sequence[CurvePoint], tension_limit: float) -> float | None:
    """The lowest wind speed among the converged ``points`` whose maximum tension
    reaches ``tension_limit`` within :data:`ACTIVE_BOUND_RTOL` (the tension bound
    active); ``None``: the bound is active at none of them."""
    reach = (1.0 - ACTIVE_BOUND_RTOL) * tension_limit
    good = sorted((pt for pt in points if pt.success and pt.max_tension >= reach), key=lambda pt: pt.wind)
    return good[0].wind if good else None


def tension_bound(problem) -> float | None:
    """The problem's upper bound (N) on the first of :data:`TENSION_OUTPUTS` it bounds."""
    bounds = problem.ocp.spec.bounds if problem.ocp is not None else ()
    for name in TENSION_OUTPUTS:
        for b in bounds:
            if b.name == name and math.isfinite(b.upper):
                return float(b.upper)
    return None


def point_folder_name(wind: float) -> str:
    return f"wind_{wind:06.2f}"


def wind_values(text: str) -> list[float]:
    """``"4:16:1"`` (start:stop:step, stop included), ``"6,8,10"`` or ``"7"`` as a sorted
    list of wind speeds; raises ``ValueError`` with the allowed forms otherwise."""
    forms = "expected START:STOP:STEP (e.g. 4:16:1), a comma-separated list or one value"
    try:
        if ":" in text:
            parts = [float(x) for x in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            a, b, step = parts
            if step <= 0 or b < a:
                raise ValueError
            n = int(math.floor((b - a) / step + 1e-9))
            values = [a + i * step for i in range(n + 1)]
        else:
            values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"wind speeds '{text}': {forms}, positive and increasing") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise ValueError(f"wind speeds '{text}': {forms}, positive and increasing")
    return sorted({round(v, 12) for v in values})


def _signal(sol: OcpSolution, name: str) -> np.ndarray | None:
    sig = sol.trajectory.signals.get(name)
    return None if sig is None else np.asarray(sig, float)


def mean_power(sol: OcpSolution) -> float:
    """The cycle's mean winch power: the objective term that averages ``winch_power``
    when there is one (the NLP's own quadrature), else the trapezoidal time average of
    ``winch_power`` over the solution's nodes (``nan`` without that output)."""
    tr = sol.transcription
    if tr is not None:
        for i, term in enumerate(tr.spec.objective):
            if term.kind == "mean_output" and term.options.get("output") == "winch_power":
                return float(sol.terms[i])
    power = _signal(sol, "winch_power")
    if power is None:
        return float("nan")
    t = sol.trajectory.tau * sol.trajectory.time_scale
    return float(np.trapezoid(power, t) / (t[-1] - t[0]))


def fill_point(pt: CurvePoint, sol: OcpSolution) -> None:
    """The point's figures from its solution."""
    pt.solution = sol
    pt.status, pt.success = sol.status, bool(sol.success)
    pt.mean_power = mean_power(sol)
    pt.period = float(sol.period)
    pt.interval_error = float(sol.interval_error)
    pt.checks = "; ".join(sol.warnings) if sol.success else ""
    for name in TENSION_OUTPUTS:
        tension = _signal(sol, name)
        if tension is not None:
            pt.max_tension = float(np.max(tension))
            break
    reel = _signal(sol, "reel_speed")
    if reel is not None:
        pt.max_reel_out_speed = float(max(np.max(reel), 0.0)) + 0.0
        pt.max_reel_in_speed = float(max(-np.min(reel), 0.0)) + 0.0


def tension_at_bound(pt: CurvePoint, tension_limit: float | None) -> bool:
    """Whether the point's maximum tension reaches ``tension_limit`` within
    :data:`ACTIVE_BOUND_RTOL` (the bound active: the rated region)."""
    if tension_limit is None or not pt.success:
        return False
    return bool(pt.max_tension >= (1.0 - ACTIVE_BOUND_RTOL) * tension_limit)


def parametric_start(declared: OcpSolution) -> OcpSolution:
    """``declared`` (a solution of a non-parametric NLP) on a parametric NLP of the same
    grid and parameters: one IPOPT warm start from its nodes and multipliers (it
    converges back to the same optimum, to IPOPT's tolerance, in a few iterations)."""
    tr = declared.transcription
    if tr is None or declared.multipliers is None:
        raise ValueError("the declared solution keeps no transcription and multipliers to start from")
    twin = Transcription(tr.model, tr.p, tr.spec, parametric=True)
    sol = solve(twin, declared.nodes, multipliers=declared.multipliers, resimulation="intervals")
    sol.problem = declared.problem
    return sol


def _parameters_at(base: np.ndarray, index: int, value: float) -> np.ndarray:
    p = base.copy()
    p[index] = value
    return p


def secant_guess(before: Guess, last: Guess, ratio: float) -> Guess:
    """The secant predictor: ``last + ratio * (last - before)`` node by node (``ratio``:
    the next step over the last one; the horizon extrapolated alike)."""
    return Guess(
        X=last.X + ratio * (last.X - before.X),
        XN=last.XN + ratio * (last.XN - before.XN),
        V=last.V + ratio * (last.V - before.V),
        T=float(last.T + ratio * (last.T - before.T)),
    )


#: the continuation's predictors: ``"secant"`` extrapolates the last two converged points
#: of the walk when that start violates the constraints at the new parameters less than
#: the last converged point does (the first step of a walk starts from the anchor as it
#: is), ``"none"`` starts every step from the last converged point
PREDICTORS = ("secant", "none")


def start_violation(tr: Transcription, guess: Guess) -> float:
    """The largest constraint violation of ``guess`` (clipped to the variable bounds, as
    IPOPT starts) at the transcription's current parameters."""
    cache = tr.solver_cache if tr.solver_cache is not None else {}
    if "constraints" not in cache:
        nlp = tr.nlp
        cache["constraints"] = ca.Function("constraints", [nlp["x"], nlp["p"]], [nlp["g"]])
    w = np.clip(tr.pack(guess), tr.lbw, tr.ubw)
    g = np.asarray(cache["constraints"](w, tr.parameters())).ravel()
    return float(np.max(np.maximum(np.maximum(tr.lbg - g, g - tr.ubg), 0.0), initial=0.0))


def _walk(
    targets: Sequence[float],
    anchor: OcpSolution,
    anchor_wind: float,
    base_p: np.ndarray,
    index: int,
    max_step: float,
    retries: int,
    predictor: str = "secant",
    on_point: Callable[[CurvePoint], None] | None = None,
) -> list[CurvePoint]:
    """Continue from ``anchor`` through ``targets`` (ordered away from the anchor)."""
    tr = anchor.transcription
    points = []
    last, last_wind = anchor, anchor_wind
    before: tuple[OcpSolution, float] | None = None
    for target in targets:
        pt = CurvePoint(wind=float(target), status="not reached", success=False)
        c0 = time.process_time()
        failures = 0
        while abs(target - last_wind) > 1e-12:
            step = math.copysign(min(max_step, abs(target - last_wind)), target - last_wind)
            wind = last_wind + step
            tr.set_parameters(_parameters_at(base_p, index, wind))
            guess, how = last.nodes, "last"
            if predictor == "secant" and before is not None:
                secant = secant_guess(before[0].nodes, last.nodes, step / (last_wind - before[1]))
                if start_violation(tr, secant) < start_violation(tr, guess):
                    guess, how = secant, "secant"
            pt.starts.append(how)
            sol = solve(tr, guess, multipliers=last.multipliers, resimulation="intervals")
            sol.problem = anchor.problem
            pt.iterations += int(sol.stats.get("iterations", 0))
            pt.build_s += float(sol.stats.get("build_s", 0.0))
            pt.tried.append((float(wind), sol.status))
            if sol.success:
                before, (last, last_wind) = (last, last_wind), (sol, wind)
                continue
            failures += 1
            if failures > retries:  # keep the last attempt's iterate and status
                fill_point(pt, sol)
                pt.wind = float(target)
                if abs(wind - target) > 1e-12:
                    pt.status = f"not reached (stopped at {wind:g}): {sol.status}"
                break
            max_step = abs(step) / 2  # the smaller step stays for the rest of the walk
        else:
            fill_point(pt, last)
        pt.cpu_s = time.process_time() - c0
        points.append(pt)
        if on_point is not None:
            on_point(pt)
    return points


def power_curve(
    problem,
    winds: Sequence[float],
    *,
    parameter: str = WIND,
    max_step: float | None = None,
    retries: int = 2,
    start: OcpSolution | None = None,
    predictor: str = "secant",
    on_point: Callable[[CurvePoint], None] | None = None,
    **solve_options,
) -> PowerCurve:
    """Optimal cycles of ``problem`` at the wind speeds ``winds`` (m/s).

    Parameters
    ----------
    problem
        A :class:`~laksa_ocp.problems.Problem` with an ``[ocp]`` section.
    winds
        The requested values of ``parameter`` (SI).
    parameter
        The continued model parameter (default the wind speed); any parameter that
        leaves the model's reference scales unchanged may be continued.
    max_step
        The largest continuation step (default: the smallest spacing of ``winds``, at
        most 1).
    retries
        Failed steps retried (each with half the step) on the way to one requested
        point before it is reported failed.
    start
        A solution of a parametric transcription of ``problem`` at its own parameters
        to start from (default: the problem solved here as ``optimize`` solves it, then
        carried onto a parametric NLP by :func:`parametric_start`).
    predictor
        How a step's start is predicted (:data:`PREDICTORS`): ``"secant"`` (default)
        extrapolates the walk's last two converged points, ``"none"`` starts from the
        last one; the multipliers are always the last converged point's.
    on_point
        Called with each point as soon as it is done (the start first), e.g. to print
        progress.
    **solve_options
        ``intervals``, ``degree``, ``refine``, ``print_level`` of the first solve
        (:func:`~laksa_ocp.ocp.problem_setup.solve_problem`).

    Returns
    -------
    PowerCurve
        One point per requested wind speed, failed ones with their status.
    """
    from .problem_setup import solve_problem

    names = list(problem.parameters)
    if parameter not in names:
        raise KeyError(f"unknown parameter '{parameter}'; allowed: {', '.join(names)}")
    index = names.index(parameter)
    if predictor not in PREDICTORS:
        raise ValueError(f"unknown predictor '{predictor}'; allowed: {', '.join(PREDICTORS)}")
    winds = sorted(float(w) for w in winds)
    if max_step is None:
        gaps = np.diff(winds)
        max_step = float(min(1.0, gaps.min())) if gaps.size else 1.0
    base_p = np.asarray(problem.p, float)
    anchor_wind = float(base_p[index])
    limit = tension_bound(problem)
    c0 = time.process_time()
    declared = start if start is not None else solve_problem(problem, **solve_options)
    first = CurvePoint(wind=anchor_wind, status=declared.status, success=bool(declared.success))
    fill_point(first, declared)
    first.iterations = int(declared.stats.get("iterations", 0))
    first.build_s = float(declared.stats.get("build_s", 0.0))
    first.tried.append((anchor_wind, declared.status))
    first.cpu_s = time.process_time() - c0
    if on_point is not None:
        on_point(first)
    if start is not None and (start.transcription is None or not start.transcription.parametric):
        raise ValueError("the start solution must come from a parametric transcription")
    if not declared.success:
        failed = [
            CurvePoint(wind=w, status=f"cold start failed: {declared.status}", success=False) for w in winds
        ]
        return PowerCurve(problem.name, parameter, failed, first, limit)
    resolve = None
    if start is None:
        c1 = time.process_time()
        start = parametric_start(declared)
        resolve = CurvePoint(wind=anchor_wind, status=start.status, success=bool(start.success))
        fill_point(resolve, start)
        resolve.iterations = int(start.stats.get("iterations", 0))
        resolve.build_s = float(start.stats.get("build_s", 0.0))
        resolve.cpu_s = time.process_time() - c1
        first.tried.append((anchor_wind, f"re-solved on the parametric NLP: {start.status}"))
        if not start.success:
            status = f"the start's parametric re-solve failed: {start.status}"
            others = [CurvePoint(wind=w, status=status, success=False) for w in winds]
            points = [
                first if abs(w - anchor_wind) <= 1e-12 else pt for w, pt in zip(winds, others, strict=True)
            ]
            return PowerCurve(problem.name, parameter, points, first, limit, resolve)
    below = [w for w in winds if w < anchor_wind - 1e-12][::-1]
    above = [w for w in winds if w > anchor_wind + 1e-12]
    points = [first] if any(abs(w - anchor_wind) <= 1e-12 for w in winds) else []
    for targets in (above, below):
        points += _walk(targets, start, anchor_wind, base_p, index, max_step, retries, predictor, on_point)
    start.transcription.set_parameters(base_p)
    points.sort(key=lambda pt: pt.wind)
    return PowerCurve(problem.name, parameter, points, first, limit, resolve)


def plot_power_curve(curve: PowerCurve, path: str | Path) -> Path:
    """Mean power, period and maximum tension against wind speed; a failed point is a
    dotted vertical line at its wind speed (its figures, those of a failed iterate, are
    not drawn). The cut-in and rated wind speeds (module docstring) are dashed lines,
    the tension bound a horizontal line on the tension panel."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(6.5, 8), sharex=True)
    good = curve.converged
    bad = [pt for pt in curve.points if not pt.success]
    rows = (("mean_power", "mean power [W]"), ("period", "period [s]"), ("max_tension", "max tension [N]"))
    for ax, (key, label) in zip(axes, rows, strict=True):
        ax.plot([pt.wind for pt in good], [getattr(pt, key) for pt in good], "o-")
        for pt in bad:
            ax.axvline(pt.wind, color="tab:red", ls=":", lw=1)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    marks = [(curve.cut_in, "tab:green", "cut-in"), (curve.rated, "tab:purple", "rated")]
    for wind, colour, name in marks:
        if wind is None:
            continue
        for ax in axes:
            ax.axvline(wind, color=colour, ls="--", lw=1)
        axes[0].plot([], [], color=colour, ls="--", label=f"{name} {wind:g} m/s")
    if curve.tension_limit is not None:
        axes[2].axhline(curve.tension_limit, color="0.4", ls="-.", lw=1, label="tension bound")
        axes[2].legend(loc="lower right")
    if bad:
        axes[0].plot([], [], color="tab:red", ls=":", label="failed")
    if bad or any(w is not None for w, _, _ in marks):
        axes[0].legend()
    axes[-1].set_xlabel(f"{curve.parameter} [{UNITS['wind'] if curve.parameter == WIND else 'SI'}]")
    axes[0].set_title(f"{curve.problem}: {len(good)} of {len(curve.points)} points converged")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
