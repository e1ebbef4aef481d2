"""Monte-Carlo flights of a saved optimal law under parameter uncertainty.

A Monte-Carlo study flies one optimal law (open loop or with its TV-LQR feedback) many
times on a plant whose parameters are drawn from given distributions (normal or uniform,
per parameter, in its SI unit, checked against its range): aerodynamic coefficients,
tether properties, the wind speed, the gust's amplitude and frequency of the
``shear_gust`` wind, ... Each run reports the time average of the law's objective
output (e.g. the winch power), whether it crashed (altitude below zero, integrator
failure or a non-finite state, with the reason) and the worst tension; the summary gives
the mean and 5/50/95 percentiles of the mean output, the crash rate and the worst
tension.

* :func:`parse_distribution` reads ``name=normal:MEAN,STD`` / ``name=uniform:LOW,HIGH``.
* :class:`FlightKernel` is everything a run needs and nothing more: the CVODES
  integrator of one law segment, the signal function (both CasADi Functions, pickled by
  their serialisation), the segments' numbers and the columns to read. It is built once
  on the client and reaches each worker once (:mod:`laksa_ocp.parallel`).
* :func:`run_montecarlo` flies the runs serially or on a Dask cluster; run ``i`` draws
  from ``numpy.random.default_rng([seed, i])``, so both give the same numbers.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..checks import ArgumentError
from ..interrupts import failure_text
from ..model import Model
from ..output import check_output_file, json_text, replacing
from ..parameters import ParameterSpec
from ..quantities import quantity
from ..system import System
from .flight import FlightOptions, Flyer, plant_model
from .optimal_law import OptimalControlLaw

DISTRIBUTIONS = ("normal", "uniform")
#: percentiles of the mean output in the summary
PERCENTILES = (5, 50, 95)
#: draws of a normal distribution outside the parameter's range are redrawn this often
#: (a truncated normal) before the distribution is refused
MAX_REDRAWS = 1000


@dataclass(frozen=True)
class Distribution:
    """Distribution of one plant parameter (values in its SI unit).

    Attributes
    ----------
    name
        Dotted parameter name, e.g. ``"aero.Czalpha"``.
    kind
        ``"normal"`` (``a`` mean, ``b`` standard deviation) or ``"uniform"`` (``a`` low,
        ``b`` high).
    a, b
        The two numbers of the distribution.
    unit
        The parameter's SI unit.
    minimum, maximum, positive
        The parameter's allowed range: a normal draw outside it is drawn again.
    """

    name: str
    kind: str
    a: float
    b: float
    unit: str = "-"
    minimum: float = -math.inf
    maximum: float = math.inf
    positive: bool = False

    def inside(self, v: float) -> bool:
        """Whether ``v`` lies in the parameter's range."""
        low_ok = v > self.minimum if self.positive else v >= self.minimum
        return low_ok and v <= self.maximum

    def draw(self, rng: np.random.Generator) -> float:
        """One value (a normal outside the range is drawn again: truncated normal)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.a, self.b))
        for _ in range(MAX_REDRAWS):
            v = float(rng.normal(self.a, self.b))
            if self.inside(v):
                return v
        raise ArgumentError(
            f"--set-dist {self.name}",
            f"normal:{self.a:g},{self.b:g} gave no value inside the range "
            f"{_range(self)} {self.unit} in {MAX_REDRAWS} draws",
        )

    def text(self) -> str:
        return f"{self.kind}:{self.a:g},{self.b:g} {self.unit}"


def _range(d: Distribution | ParameterSpec) -> str:
    lo = "(" if d.positive else "["
    return f"{lo}{d.minimum:g}, {d.maximum:g}]"


def parse_distribution(
    text: str, specs: Mapping[str, ParameterSpec], option: str = "--set-dist"
) -> Distribution:
    """Read ``name=normal:MEAN,STD`` or ``name=uniform:LOW,HIGH`` (optionally
    ``...:UNIT``, which must be the parameter's SI unit).

    Parameters
    ----------
    text
        The option's value.
    specs
        The model's parameter schema by name (units and ranges).
    option
        The option's name, for the messages.

    Raises
    ------
    ArgumentError
        Naming the option (and parameter) and what is allowed: an unknown parameter or
        distribution, numbers that are not two finite numbers, a standard deviation
        <= 0, ``LOW >= HIGH``, a unit other than the parameter's, a mean or a uniform
        interval outside the parameter's range.
    """
    if "=" not in text:
        raise ArgumentError(option, f"expected NAME=normal:MEAN,STD or NAME=uniform:LOW,HIGH, got '{text}'")
    name, rhs = (s.strip() for s in text.split("=", 1))
    where = f"{option} {name}"
    if name not in specs:
        close = [k for k in specs if k.split(".")[-1].lower() == name.split(".")[-1].lower()]
        hint = f" (did you mean {', '.join(close)}?)" if close else ""
        raise ArgumentError(where, f"unknown parameter '{name}'{hint}")
    spec = specs[name]
    parts = rhs.split(":")
    if len(parts) not in (2, 3) or parts[0].strip() not in DISTRIBUTIONS:
        raise ArgumentError(
            where, f"expected normal:MEAN,STD or uniform:LOW,HIGH (values in {spec.unit}), got '{rhs}'"
        )
    kind = parts[0].strip()
    if len(parts) == 3 and parts[2].strip() != spec.unit:
        raise ArgumentError(
            where, f"unit '{parts[2].strip()}' is not the parameter's unit '{spec.unit}' (give values in it)"
        )
    try:
        a, b = (float(s) for s in parts[1].split(","))
    except ValueError:
        raise ArgumentError(where, f"expected two numbers separated by a comma, got '{parts[1]}'") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ArgumentError(where, f"expected finite numbers, got '{parts[1]}'")
    d = Distribution(name, kind, a, b, spec.unit, spec.minimum, spec.maximum, spec.positive)
    if kind == "normal":
        if b <= 0:
            raise ArgumentError(where, f"the standard deviation must be > 0, got {b:g}")
        if not d.inside(a):
            raise ArgumentError(
                where, f"mean {a:g} {spec.unit} is outside the parameter's range {_range(spec)} {spec.unit}"
            )
    else:
        if not a < b:
            raise ArgumentError(where, f"need LOW < HIGH, got {a:g}, {b:g}")
        if not (d.inside(a) and d.inside(b)):
            raise ArgumentError(
                where,
                f"[{a:g}, {b:g}] {spec.unit} is not inside the parameter's range {_range(spec)} {spec.unit}",
            )
    return d


@dataclass
class FlightKernel:
    """What a Monte-Carlo run needs: picklable (CasADi Functions serialise), built once.

    Attributes
    ----------
    integrator
        CVODES over one law segment, ``(x0, p) -> xf`` at ``samples`` points, ``p =
        [start, length, plant parameters, segment polynomials]``.
    signals
        ``(tau, x, p)`` -> controls and outputs at ``samples`` points (mapped).
    signals_one
        The same at one point (the initial state).
    scales
        ``p -> (L, T, F)`` reference scales of the plant.
    pieces
        ``(a, c, q)`` of every segment flown: its bounds (tau) and polynomials.
    x0
        Initial state (flown states of the optimal orbit).
    p_nominal, parameter_names
        Nominal plant parameters and their names.
    samples
        Output samples per segment.
    period
        Period of the law (tau).
    output, output_column, output_quantity, output_projection
        The averaged output, its first column in the signal table, its quantity and
        the projection (or one-hot component) applied to a vector output.
    tension_columns, tension_quantity
        Columns of the scalar ``tension*`` outputs of force quantity.
    altitude_column
        Column of the output ``altitude`` (``None``: no ground check).
    gusty
        Whether the plant's wind is ``shear_gust`` (a gust phase can be drawn).
    """

    integrator: ca.Function
    signals: ca.Function
    signals_one: ca.Function
    scales: ca.Function
    pieces: list[tuple[float, float, np.ndarray]]
    x0: np.ndarray
    p_nominal: np.ndarray
    parameter_names: list[str]
    samples: int
    period: float
    output: str
    output_column: int
    output_quantity: str
    output_projection: np.ndarray
    tension_columns: list[int]
    tension_quantity: str = "force"
    altitude_column: int | None = None
    gusty: bool = False

    @classmethod
    def build(
        cls,
        law: OptimalControlLaw,
        *,
        periods: float = 2.0,
        wind: str | None = None,
        options: FlightOptions | None = None,
        output: str | None = None,
    ) -> FlightKernel:
        """The kernel of ``law`` flown for ``periods`` periods on its orbit's model
        (with the plant wind model ``wind``), averaging ``output`` (default: the output
        of the orbit's ``mean_output`` objective term).

        The kernel's functions are interpreted CasADi (their serialisation is
        self-contained; a compiled kernel would tie the workers to a shared object)."""
        o = law.orbit
        opts = options or FlightOptions()
        opts = FlightOptions(**{**asdict(opts), "compiled": False})
        plant = plant_model(o.model, wind)
        flyer = Flyer(System(plant, law), opts)
        tau1 = periods * o.period
        b = [0.0, *law.breakpoints(plant, o.p, 0.0, tau1), tau1]
        pieces = [
            (a, c, flyer.kernel_parameters(a, c, o.p)[plant.n_parameters :])
            for a, c in zip(b[:-1], b[1:], strict=True)
        ]
        columns = _output_columns(plant)
        term = o.objective_term
        name = output
        projection = np.ones(1)
        if name is None:
            if term is None or term.kind != "mean_output":
                raise ArgumentError(
                    "output", "the law has no mean_output objective: name the output to average"
                )
            name = term.options["output"]
            if "projection" in term.options:
                projection = np.asarray(term.options["projection"], float)
            elif "component" in term.options and name in columns:
                projection = np.eye(columns[name][1])[int(term.options["component"])]
        if name not in columns:
            raise ArgumentError("output", f"'{name}' is not an output of {plant.name}")
        col, size, qty = columns[name]
        if size != projection.size:
            raise ArgumentError("output", f"'{name}' has {size} components: give a scalar output")
        tensions = [
            c for n, (c, s, q) in columns.items() if n.startswith("tension") and s == 1 and q == "force"
        ]
        sig = flyer.kernels.signals
        return cls(
            integrator=flyer.integrator,
            signals=sig.map(f"{sig.name()}_samples", "serial", opts.samples, [2], []),
            signals_one=sig,
            scales=plant.scales,
            pieces=pieces,
            x0=np.asarray(o.x0(), float),
            p_nominal=np.asarray(o.p, float),
            parameter_names=list(plant.parameter_names),
            samples=opts.samples,
            period=float(o.period),
            output=name,
            output_column=col,
            output_quantity=qty,
            output_projection=projection,
            tension_columns=tensions,
            altitude_column=columns["altitude"][0] if "altitude" in columns else None,
            gusty=plant.options.get("wind") == "shear_gust" and flyer.segments is not None,
        )

    def gust_shift(self, p: np.ndarray, phase: float) -> float:
        """The time shift (tau) of the plant that gives the ``shear_gust`` wind the
        phase ``phase`` [rad] relative to the law: ``phase / Omega_w`` (0 without gust)."""
        if phase == 0.0:
            return 0.0
        if not self.gusty:
            raise ArgumentError("gust phase", "needs the plant's wind to be shear_gust (--wind shear_gust)")
        omega = float(p[self.parameter_names.index("environment.gust_frequency")]) * float(self.scales(p)[1])
        return phase / omega if omega > 0 else 0.0

    def fly(self, p: np.ndarray, gust_phase: float = 0.0) -> RunResult:
        """One flight on the plant parameters ``p`` (SI mean output, worst tension,
        crash and its reason), with the gust (``shear_gust`` wind) at ``gust_phase``
        [rad] when the law starts.

        The phase is a shift ``d`` of the plant's time: the plant flies ``[a + d, c +
        d]`` while each segment's law polynomials are shifted by ``d`` too (the law
        depends on time only through ``tau - q[0]``), so the law is flown unchanged and
        only the gust ``sin(Omega_w tau)`` starts at ``Omega_w d``."""
        p = np.asarray(p, float)
        L, T, F = (float(v) for v in self.scales(p))
        out_si = quantity(self.output_quantity).scale(L, T, F)
        force_si = quantity(self.tension_quantity).scale(L, T, F)
        d = self.gust_shift(p, gust_phase)
        pieces = [(a + d, c + d, np.concatenate([[q[0] + d], q[1:]])) for a, c, q in self.pieces]
        x = self.x0
        a0, _, q0 = pieces[0]
        first = np.asarray(self.signals_one(a0, x, np.concatenate([p, q0]))).ravel()
        taus, rows = [a0], [first]
        crashed, reason = False, ""
        for a, c, q in pieces:
            kp = np.concatenate([p, q])
            try:
                xs = np.asarray(self.integrator(x0=x, p=np.concatenate([[a, c - a], kp]))["xf"]).T
            except RuntimeError as exc:
                reason = f"integrator failure after t = {(a - d) * T:.4g} s: {failure_text(exc)}"
                crashed = True
                break
            if not np.all(np.isfinite(xs)):
                crashed, reason = True, f"state became non-finite after t = {(a - d) * T:.4g} s"
                break
            tt = a + (c - a) * np.arange(1, self.samples + 1) / self.samples
            table = np.asarray(self.signals(tt.reshape(1, -1), xs.T, kp)).T
            low = (
                np.flatnonzero(table[:, self.altitude_column] <= 0)
                if self.altitude_column is not None
                else []
            )
            if len(low):  # kept up to the first sample on or below the ground
                taus.extend(tt[: low[0] + 1])
                rows.extend(table[: low[0] + 1])
                crashed, reason = True, f"altitude below zero at t = {(tt[low[0]] - d) * T:.4g} s"
                break
            taus.extend(tt)
            rows.extend(table)
            x = xs[-1]
        tau, tab = np.asarray(taus) - d, np.vstack(rows)
        tension = tab[:, self.tension_columns] * force_si if self.tension_columns else np.zeros((len(tau), 0))
        worst = float(np.max(tension)) if tension.size and np.all(np.isfinite(tension)) else float("nan")
        sig = (
            tab[:, self.output_column : self.output_column + self.output_projection.size]
            @ self.output_projection
        )
        # from the second period on when two were flown (the transient from the optimal
        # state into the perturbed plant's orbit left out), else the whole flight
        window = tau >= (self.period if tau[-1] >= 2 * self.period - 1e-9 else tau[0])
        mean = float("nan")
        if window.sum() >= 2:
            t = tau[window]
            mean = float(np.trapezoid(sig[window], t) / (t[-1] - t[0])) * out_si
        return RunResult(-1, {}, mean, worst, crashed, reason, float(tau[-1] * T))


def _output_columns(model: Model) -> dict[str, tuple[int, int, str]]:
    """``name -> (first column, size, quantity)`` of the outputs in the signal table."""
    col, cols = model.n_controls, {}
    for v in model.outputs:
        cols[v.name] = (col, v.size, v.quantity)
        col += v.size
    return cols


@dataclass
class RunResult:
    """One Monte-Carlo flight.

    Attributes
    ----------
    run
        Its index (its draws come from ``default_rng([seed, run])``).
    parameters
        The drawn plant parameters (SI).
    mean_output
        Time average of the output over the window (SI; ``nan`` if too short).
    worst_tension
        Largest tension over the flight [N].
    crashed, reason
        Whether the flight crashed and why.
    t_end_s
        Time reached [s].
    gust_phase
        Phase of the gust at the start [rad].
    """

    run: int
    parameters: dict[str, float]
    mean_output: float
    worst_tension: float
    crashed: bool
    reason: str
    t_end_s: float
    gust_phase: float = 0.0


@dataclass(frozen=True)
class MonteCarloSpec:
    """The draws of a study.

    Attributes
    ----------
    distributions
        One per uncertain parameter.
    runs
        Number of flights, >= 1.
    seed
        Base seed: run ``i`` draws from ``default_rng([seed, i])``.
    gust_phase
        Also draw each run's gust phase uniformly in ``[0, 2 pi)`` (after its
        parameters; the plant's wind must be ``shear_gust``).
    """

    distributions: tuple[Distribution, ...] = ()
    runs: int = 200
    seed: int = 0
    gust_phase: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise ArgumentError("runs", f"expected an integer >= 1, got {self.runs!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ArgumentError("seed", f"expected an integer >= 0, got {self.seed!r}")

    def draw(self, run: int) -> tuple[dict[str, float], float]:
        """The parameters and the gust phase [rad] of run ``run`` (independent of the
        order runs are flown)."""
        rng = np.random.default_rng([self.seed, run])
        values = {d.name: d.draw(rng) for d in self.distributions}
        return values, float(rng.uniform(0.0, 2 * np.pi)) if self.gust_phase else 0.0


def fly_run(kernel: FlightKernel, spec: MonteCarloSpec, run: int) -> RunResult:
    """Fly run ``run`` of ``spec`` with ``kernel``."""
    drawn, phase = spec.draw(run)
    p = kernel.p_nominal.copy()
    for k, v in drawn.items():
        p[kernel.parameter_names.index(k)] = v
    res = kernel.fly(p, phase)
    res.run, res.parameters, res.gust_phase = run, drawn, phase
    return res


def fly_runs(kernel: FlightKernel, spec: MonteCarloSpec, runs: Sequence[int]) -> list[RunResult]:
    """Fly several runs (one task of a parallel study)."""
    return [fly_run(kernel, spec, i) for i in runs]


@dataclass
class MonteCarloResult:
    """Runs and summary of a study.

    Attributes
    ----------
    runs
        Every run, crashed ones included, in run order.
    output, output_unit
        The averaged output.
    spec
        The draws.
    wall_s
        Wall time of the flights [s] (on a cluster: from sending the kernel to the
        last result; the cluster's start is ``payload["cluster_start_s"]``).
    workers
        Number of workers (0: serial).
    payload
        Parallel runs only: size of the pickled kernel [bytes], its unpickling time
        [s], the cluster's start time [s] (see :func:`laksa_ocp.parallel.map_chunks`).
    """

    runs: list[RunResult]
    output: str
    output_unit: str
    spec: MonteCarloSpec
    wall_s: float
    workers: int = 0
    payload: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """Mean and percentiles of the mean output and the worst tension over the runs
        that did not crash (``worst_tension_N``), crash rate over all runs, and the
        worst tension over all runs up to their crash (``worst_tension_all_runs_N``:
        a kite hitting the ground loads its lines far beyond flight)."""
        ok = np.array([r.mean_output for r in self.runs if not r.crashed and math.isfinite(r.mean_output)])
        worst = [r.worst_tension for r in self.runs if not r.crashed and math.isfinite(r.worst_tension)]
        worst_all = [r.worst_tension for r in self.runs if math.isfinite(r.worst_tension)]
        crashes = [r for r in self.runs if r.crashed]
        out: dict[str, Any] = {
            "output": self.output,
            "unit": self.output_unit,
            "runs": len(self.runs),
            "seed": self.spec.seed,
            "gust_phase_drawn": self.spec.gust_phase,
            "distributions": {d.name: d.text() for d in self.spec.distributions},
            "crashes": len(crashes),
            "crash_rate": len(crashes) / len(self.runs),
            "crash_reasons": {r.run: r.reason for r in crashes},
            "mean": float(np.mean(ok)) if ok.size else float("nan"),
            "worst_tension_N": max(worst) if worst else float("nan"),
            "worst_tension_all_runs_N": max(worst_all) if worst_all else float("nan"),
            "wall_time_s": self.wall_s,
            "workers": self.workers,
            **({"payload": self.payload} if self.payload else {}),
        }
        for q in PERCENTILES:
            out[f"p{q}"] = float(np.percentile(ok, q)) if ok.size else float("nan")
        return out

    def summary_text(self) -> str:
        s = self.summary()
        u = self.output_unit
        return "\n".join(
            [
                f"{s['runs']} runs, {s['crashes']} crashed (crash rate {100 * s['crash_rate']:.1f} %)",
                f"  mean {self.output}: {s['mean']:.6g} {u}; percentiles 5/50/95: "
                f"{s['p5']:.6g} / {s['p50']:.6g} / {s['p95']:.6g} {u}",
                f"  worst tension {s['worst_tension_N']:.6g} N (crashed runs included "
                f"{s['worst_tension_all_runs_N']:.6g} N); {self.wall_s:.2f} s wall"
                + (f" on {self.workers} workers" if self.workers else " (serial)"),
            ]
        )

    def write(self, path: str | Path) -> list[Path]:
        """Write the runs as CSV (``<stem>.csv``) and runs plus summary as JSON
        (``<stem>.json``) next to ``path``; the files written.

        Both texts are made before either file is touched; each file is written to a
        temporary file beside it (:func:`laksa_ocp.output.replacing`) and the two are
        renamed into place only once both are written: a failure or an interrupt leaves
        the previous files (or none), never a partial one."""
        path = Path(path)
        stem = path.with_suffix("") if path.suffix in (".csv", ".json") else path
        csv_path, json_path = stem.with_suffix(".csv"), stem.with_suffix(".json")
        for target in (csv_path, json_path):
            check_output_file(target)
        texts = {
            csv_path: self._csv_text(),
            json_path: json_text({"summary": self.summary(), "runs": [asdict(r) for r in self.runs]}),
        }
        csv_path.parent.mkdir(parents=True, exist_ok=True)
        with contextlib.ExitStack() as stack:  # both renamed only once both are written
            for target, text in texts.items():
                stack.enter_context(replacing(target, "wb")).write(text.encode())
        return [csv_path, json_path]

    def _csv_text(self) -> str:
        names = [d.name for d in self.spec.distributions]
        buffer = io.StringIO(newline="")
        w = csv.writer(buffer)
        w.writerow(
            [
                "run",
                *names,
                f"mean_{self.output}",
                "worst_tension_N",
                "crashed",
                "reason",
                "t_end_s",
                "gust_phase_rad",
            ]
        )
        for r in self.runs:
            w.writerow(
                [r.run, *(repr(r.parameters[n]) for n in names), repr(r.mean_output),
                 repr(r.worst_tension), int(r.crashed), r.reason, repr(r.t_end_s), repr(r.gust_phase)]
            )  # fmt: skip
        return buffer.getvalue()


def run_montecarlo(
    kernel: FlightKernel,
    spec: MonteCarloSpec,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> MonteCarloResult:
    """Fly the runs of ``spec``: serially, or on Dask (``workers``: a LocalCluster of
    that many single-threaded processes; ``scheduler``: an existing cluster's address).

    Parameters
    ----------
    kernel
        The flight (:meth:`FlightKernel.build`).
    spec
        The draws.
    workers, scheduler
        Where to fly (at most one; neither: serially in this process).
    chunk
        Runs per task (default: about four tasks per worker, at most 8 runs).
    progress
        ``progress(done, total, crashed)`` after every finished task.
    """
    from ..parallel import map_chunks

    qty = quantity(kernel.output_quantity)
    runs = list(range(spec.runs))
    if workers is None and scheduler is None:
        t0 = time.perf_counter()
        results: list[RunResult] = []
        for i in runs:
            results.append(fly_run(kernel, spec, i))
            if progress is not None:
                progress(len(results), len(runs), sum(r.crashed for r in results))
        return MonteCarloResult(results, kernel.output, qty.unit, spec, time.perf_counter() - t0)
    done = [0, 0]

    def on_chunk(part: list[RunResult]) -> None:
        done[0] += len(part)
        done[1] += sum(r.crashed for r in part)
        if progress is not None:
            progress(done[0], len(runs), done[1])

    parts, n_workers, payload = map_chunks(
        fly_runs, kernel, runs, spec, workers=workers, scheduler=scheduler, chunk=chunk, on_result=on_chunk
    )
    results = sorted((r for part in parts for r in part), key=lambda r: r.run)
    return MonteCarloResult(results, kernel.output, qty.unit, spec, payload["tasks_s"], n_workers, payload)


def load_law(folder: str | Path, feedback: str = "lqr", problem: str | None = None):
    """The problem and the optimal law saved in ``folder`` (by ``laksa-ocp optimize
    --out``), as ``laksa-ocp simulate PROBLEM --law FOLDER --feedback ...`` flies it.

    Parameters
    ----------
    folder
        The solution folder.
    feedback
        ``"lqr"``: with its periodic TV-LQR gains (read from the folder's
        ``gains.npz`` when they match, else built and saved there); ``"none"``: open
        loop.
    problem
        The problem it solves (default: the one recorded in the folder).

    Returns
    -------
    tuple
        ``(problem, law)``.
    """
    from .reference import saved_orbit
    from .tvlqr import gains_for_folder

    if feedback not in ("none", "lqr"):
        raise ArgumentError("feedback", f"expected 'none' or 'lqr', got {feedback!r}")
    prob, orbit = saved_orbit(folder, problem)
    gains = gains_for_folder(folder, orbit)[0] if feedback == "lqr" else None
    return prob, OptimalControlLaw(orbit, gains)
