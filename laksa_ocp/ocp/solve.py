"""Solve a transcription with IPOPT, check it by re-simulation, return an
:class:`OcpSolution`."""

from __future__ import annotations

import json
import time
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..exceptions import ResultFileError
from ..interrupts import raise_if_interrupted
from ..output import StagedFolder, json_text
from ..physical import physical_warnings
from ..results import Trajectory
from .collocation import Guess, Transcription
from .monitor import IterationMonitor, watched
from .native import limit_blas_threads
from .spec import MUMPS_ORDERINGS, SolverOptions

#: an interval re-simulation mismatch above this (relative to each state's range) means
#: the collocation polynomials do not describe a trajectory of the model at all (mesh
#: refinement aims at 1e-4; a declared grid before refinement is typically 1e-3 to 1e-2)
MAX_INTERVAL_ERROR = 0.1

#: format tag of ``nodes.npz``
NODES_FORMAT = "laksa-ocp solution nodes"


@dataclass
class OcpSolution:
    """Result of an optimal-control solve.

    Attributes
    ----------
    success
        IPOPT reported success (or an acceptable level).
    status
        IPOPT's return status.
    objective
        Value of the first objective term in SI (e.g. W for power, N for traction).
    terms
        Every objective term's value in SI, by position.
    cost
        The NLP cost (weighted sum, sign-adjusted).
    period
        Horizon [s].
    nodes
        Node values (the raw solution), see :class:`~laksa_ocp.ocp.collocation.Guess`.
    trajectory
        States, controls and outputs at every node, SI, as a :class:`Trajectory`.
    resimulation_error
        Max relative state mismatch over the horizon when the optimal controls are
        re-integrated with CVODES open loop from the optimal initial state (``nan`` if
        not run). On an unstable orbit this grows with the orbit's largest Floquet
        multiplier whatever the discretisation; see ``interval_error``.
    interval_error
        Discretisation check: the same mismatch when every interval is re-integrated
        from its own node, so errors cannot accumulate (``nan`` if not run).
    interval_errors
        That mismatch interval by interval, shape ``(N,)`` (``None`` if not run): where
        the grid is too coarse.
    violations
        Worst-violated constraints by name at the returned iterate.
    stats
        Solver statistics (iterations, times, homotopy stages) and NLP size.
    problem
        Name of the problem solved (if any).
    transcription
        The NLP it solves (not saved).
    multipliers
        IPOPT's ``(lam_x, lam_g)`` at the returned iterate (not saved).
    """

    success: bool
    status: str
    objective: float
    terms: list[float]
    cost: float
    period: float
    nodes: Guess
    trajectory: Trajectory
    resimulation_error: float = float("nan")
    interval_error: float = float("nan")
    interval_errors: np.ndarray | None = field(default=None, repr=False)
    violations: list[tuple[str, float]] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    problem: str = ""
    transcription: Transcription | None = field(default=None, repr=False)
    multipliers: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    @property
    def warnings(self) -> list[str]:
        """Why the solution is not physically meaningful, if it is not: impossible states
        at the nodes (compressive lines, the vehicle below ground, non-finite values) or
        an interval re-simulation mismatch above :data:`MAX_INTERVAL_ERROR` (the grid
        does not resolve the solution). Empty when nothing is wrong."""
        out = list(self.trajectory.warnings)
        if not np.isfinite(self.objective):
            out.append(f"the objective is not finite ({self.objective})")
        err = self.interval_error
        if np.isinf(err) or (np.isfinite(err) and err > MAX_INTERVAL_ERROR):
            out.append(
                f"interval re-simulation mismatch {err:.2e} > {MAX_INTERVAL_ERROR:g}: "
                "the collocation grid does not resolve this solution"
            )
        return out

    @property
    def good(self) -> bool:
        """Converged and physically meaningful (no :attr:`warnings`)."""
        return self.success and not self.warnings

    def summary(self) -> str:
        lines = [
            f"{'converged' if self.success else 'FAILED'}: {self.status}",
            f"  objective {self.objective:.6g}   horizon {self.period:.4f} s",
            f"  NLP {self.stats.get('variables')} variables, {self.stats.get('constraints')} constraints; "
            f"{self.stats.get('iterations')} iterations; build {self.stats.get('build_s', 0):.2f} s, "
            f"solve {self.stats.get('solve_s', 0):.2f} s",
            f"  re-simulation mismatch over the horizon {self.resimulation_error:.2e}, "
            f"interval by interval {self.interval_error:.2e}",
        ]
        ref = self.stats.get("refinement")
        if ref:
            grids = " -> ".join(str(r["intervals"]) for r in ref["passes"])
            lines.append(f"  grid refined {grids} intervals: {ref['stopped']}")
        if self.violations:
            lines.append("  worst violations: " + "; ".join(f"{n} {v:.2e}" for n, v in self.violations))
        lines.extend(f"  WARNING: {w}" for w in self.warnings)
        return "\n".join(lines)

    def save(self, folder: str | Path) -> Path:
        """Write the solution to ``folder``: ``trajectory.npz`` (SI signals at every
        node, named), ``nodes.npz`` (the raw NLP solution, enough to rebuild the optimal
        law with the problem) and ``summary.json``.

        The files are written beside ``folder`` and renamed into place
        (:class:`~laksa_ocp.output.StagedFolder`): a solution that is not :attr:`good`
        goes to ``<folder>.failed`` and leaves ``folder`` as it was. Returns where the
        files went."""
        with StagedFolder(folder) as staged:
            self.write_files(staged.path)
            return staged.commit(self.good)

    def write_files(self, folder: str | Path) -> None:
        """Write the three files of :meth:`save` into the existing folder ``folder``."""
        folder = Path(folder)
        self.trajectory.save(folder / "trajectory.npz")
        tr = self.transcription
        extra = {}
        if tr is not None:
            extra = {
                "fractions": tr.fractions,
                "control_index": tr.control_of,
                "degree": tr.d,
                "scheme": tr.spec.collocation.scheme,
                "state_names": np.asarray(tr.state_names),
                "decision_names": np.asarray(tr.decision_names),
                "extra_derivatives": tr.spec.extra_derivatives,
                "time_scale": tr.time_scale,
            }
        np.savez(
            folder / "nodes.npz",
            format=NODES_FORMAT,
            X=self.nodes.X,
            XN=self.nodes.XN,
            V=self.nodes.V,
            T=self.nodes.T,
            problem=self.problem,
            **extra,
        )
        info = {
            "problem": self.problem,
            "success": self.success,
            "status": self.status,
            "objective": self.objective,
            "terms": self.terms,
            "period_s": self.period,
            "resimulation_error": self.resimulation_error,
            "interval_error": self.interval_error,
            "violations": self.violations,
            "warnings": self.warnings,
            "stats": self.stats,
        }
        (folder / "summary.json").write_text(json_text(info))


@dataclass
class SavedSolution:
    """A solution read back by :func:`load_solution`: the node values, the SI node
    trajectory and the summary (objective, status, statistics)."""

    problem: str
    nodes: Guess
    trajectory: Trajectory
    summary: dict[str, Any]
    grid: dict[str, Any]


def load_solution(folder: str | Path) -> SavedSolution:
    """Read a folder written by :meth:`OcpSolution.save`.

    Raises
    ------
    ResultFileError
        If ``folder`` lacks ``nodes.npz``, ``trajectory.npz`` or ``summary.json``, or one
        of them is truncated, corrupt or foreign (the message names the file and what
        is missing).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ResultFileError(f"{folder}: no such folder (not a saved optimal-control solution)")
    for name in ("nodes.npz", "trajectory.npz", "summary.json"):
        if not (folder / name).exists():
            raise ResultFileError(f"{folder / name}: missing (not a saved optimal-control solution?)")
    path = folder / "nodes.npz"
    try:
        with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
            missing = [k for k in ("X", "XN", "V", "T") if k not in z.files]
            if missing:
                raise ResultFileError(
                    f"{path}: missing {', '.join(missing)} (not the nodes of an optimal-control solution)"
                )
            nodes = Guess(X=z["X"], XN=z["XN"], V=z["V"], T=float(z["T"]))
            grid = {k: z[k] for k in z.files if k not in ("X", "XN", "V", "T", "format")}
    except (OSError, EOFError, ValueError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
        raise ResultFileError(f"{path}: unreadable (truncated or corrupt?): {exc}") from None
    if nodes.X.ndim != 3 or nodes.V.ndim != 2 or nodes.X.shape[0] != nodes.V.shape[0]:
        raise ResultFileError(f"{path}: node arrays of inconsistent shapes (corrupt?)")
    grid = {k: (v.tolist() if v.ndim else v.item()) for k, v in grid.items()}
    path = folder / "summary.json"
    try:
        summary = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultFileError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(summary, dict):
        raise ResultFileError(f"{path}: expected a JSON object (the solution's summary)")
    return SavedSolution(
        problem=str(grid.pop("problem", summary.get("problem", ""))),
        nodes=nodes,
        trajectory=Trajectory.load(folder / "trajectory.npz"),
        summary=summary,
        grid=grid,
    )


#: IPOPT settings of a warm-started homotopy stage (multipliers from the previous stage)
WARM_START = {
    "warm_start_init_point": "yes",
    "mu_init": 1e-4,
    "warm_start_bound_push": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
}


#: IPOPT settings of a warm start from multipliers mapped to another grid (mesh
#: refinement, coarse-to-fine): the point is close to the optimum, so the barrier starts
#: near its final value (IPOPT's monotone strategy uses ``mu_init``; on traction's
#: refinement 1e-9 took 6 and 2 iterations per pass where 1e-4 took 101, 50 and 502;
#: the adaptive strategy chooses its own)
GRID_WARM_START = {**WARM_START, "mu_init": 1e-9}


def structured_derivatives(tr: Transcription) -> dict[str, ca.Function]:
    """The ``jac_g`` (and, when available, ``hess_lag``) options of IPOPT for ``tr``
    (built once per parametric transcription, see ``tr.solver_cache``)."""
    cache = getattr(tr, "solver_cache", None)
    if cache is not None and "derivatives" in cache:
        return cache["derivatives"]
    out = {"jac_g": tr.structured_jacobian()}
    hess = tr.structured_hessian()
    if hess is not None:
        out["hess_lag"] = hess
    if cache is not None:
        cache["derivatives"] = out
    return out


def build_solver(
    tr: Transcription, solver: SolverOptions | None = None, derivatives: dict | None = None
) -> tuple[ca.Function, float]:
    """The IPOPT solver of a transcription (structured exact Hessian and Jacobian)
    and its build time in seconds.

    ``derivatives``: the ``hess_lag``/``jac_g`` functions of an earlier build to reuse
    (a second solver with other IPOPT settings on the same NLP). A parametric
    transcription keeps its solvers by settings (``tr.solver_cache``): a second request
    returns the first build and a build time of zero.
    """
    o = solver or tr.spec.solver
    cache = getattr(tr, "solver_cache", None)
    key = ("solver", repr(o))
    if cache is not None and key in cache:
        return cache[key], 0.0
    opts = {
        "ipopt.linear_solver": o.linear_solver,
        "ipopt.max_iter": o.max_iter,
        "ipopt.tol": o.tol,
        "ipopt.acceptable_tol": o.acceptable_tol,
        "ipopt.print_level": o.print_level,
        "ipopt.mu_strategy": o.mu_strategy,
        "ipopt.sb": "yes",
        **({"ipopt.mumps_pivot_order": MUMPS_ORDERINGS[o.ordering]} if o.linear_solver == "mumps" else {}),
        "print_time": False,
        "error_on_fail": False,
        **{f"ipopt.{k}": v for k, v in o.extra.items()},
    }
    t0 = time.perf_counter()
    limit_blas_threads(o.blas_threads)
    opts.update(structured_derivatives(tr) if derivatives is None else derivatives)
    nlp = tr.nlp
    monitor = IterationMonitor(nlp["x"].numel(), nlp["g"].numel(), nlp["p"].numel(), tr.lbg, tr.ubg)
    opts["iteration_callback"] = monitor
    solver_fn = ca.nlpsol("ocp", "ipopt", nlp, opts)
    solver_fn.monitor = monitor  # kept alive with the solver; see laksa_ocp.ocp.monitor
    if cache is not None:
        cache[key] = solver_fn
    return solver_fn, time.perf_counter() - t0


def run_stage(
    tr: Transcription,
    solver_fn: ca.Function,
    w0: np.ndarray,
    params: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """One IPOPT run from ``w0`` with NLP parameters ``params`` (and optionally other
    variable bounds than the transcription's, and initial multipliers for a warm
    start)."""
    lbw, ubw = bounds if bounds is not None else (tr.lbw, tr.ubw)
    t0, cpu0 = time.perf_counter(), time.process_time()
    args = {"x0": np.clip(w0, lbw, ubw), "p": params, "lbx": lbw, "ubx": ubw, "lbg": tr.lbg, "ubg": tr.ubg}
    if multipliers is not None:
        args["lam_x0"], args["lam_g0"] = multipliers
    with watched(getattr(solver_fn, "monitor", None), f"[{tr.N} intervals] "):
        res = solver_fn(**args)
    stats = dict(solver_fn.stats())
    stats["solve_s"] = time.perf_counter() - t0
    stats["cpu_s"] = time.process_time() - cpu0
    stats["g"] = np.asarray(res["g"]).ravel()
    stats["f"] = float(res["f"])
    stats["multipliers"] = (np.asarray(res["lam_x"]).ravel(), np.asarray(res["lam_g"]).ravel())
    return np.asarray(res["x"]).ravel(), stats


def inertia_corrections(stats: dict[str, Any]) -> int:
    """Iterations of an IPOPT run whose KKT matrix needed a regularisation (IPOPT's
    ``lg(rg)`` column) to get the right inertia: a measure of the non-convexity met."""
    sizes = stats.get("iterations", {}).get("regularization_size", [])
    return int(sum(1 for r in sizes if r > 0))


def solve_transcription(
    tr: Transcription,
    guess: Guess,
    solver: SolverOptions | None = None,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, dict[str, Any], float]:
    """Run IPOPT from ``guess`` through the spec's homotopy stages; returns the last
    iterate, its stats (with ``stages``: one summary per stage) and the build time.

    With ``homotopy.release_horizon`` and a free horizon, the stages run with the
    horizon held at its guess and one more stage frees it. A failed intermediate stage
    stops the continuation; its iterate is returned.

    With ``multipliers`` (``lam_x``, ``lam_g`` of the NLP, e.g. mapped from a coarser
    grid by :mod:`laksa_ocp.ocp.refine`) the homotopy is skipped: one IPOPT warm start
    of the problem itself from ``guess`` and those multipliers.
    """
    t0 = time.perf_counter()
    derivs = structured_derivatives(tr)
    o = solver or tr.spec.solver
    warm = multipliers is not None
    solver_fn = None
    if not warm:
        solver_fn, _ = build_solver(tr, solver, derivs)
    warm_fn = None
    if tr.spec.homotopy.warm_start or warm:
        options = GRID_WARM_START if warm else WARM_START
        warm_fn, _ = build_solver(tr, replace(o, extra={**options, **o.extra}), derivs)
    build = time.perf_counter() - t0
    w_guess = tr.pack(guess)
    hom = tr.spec.homotopy
    plan: list[tuple[float, bool]] = [(s, False) for s in (hom.stages or (1.0,))]
    hold = tr.T_index is not None and hom.release_horizon and not warm
    if warm:
        plan = [(1.0, False)]
    elif hold:
        plan = [(s, True) for s, _ in plan] + [(1.0, False)]
    held = (tr.lbw.copy(), tr.ubw.copy())
    if hold:
        held[0][tr.T_index] = held[1][tr.T_index] = w_guess[tr.T_index]
    w, stats, summaries = w_guess, {"multipliers": multipliers}, []
    for n, (s, fixed_T) in enumerate(plan):
        warm_now = warm_fn is not None and (n > 0 or warm)
        w, stats = run_stage(
            tr,
            warm_fn if warm_now else solver_fn,
            w,
            tr.parameters(s, hom.tracking_weight, w_guess),
            held if fixed_T else None,
            stats["multipliers"] if warm_now else None,
        )
        status = str(stats.get("return_status", "unknown"))
        summaries.append(
            {
                "s": s,
                "horizon": "held" if fixed_T else ("free" if tr.T_index is not None else "fixed"),
                "status": status,
                "iterations": int(stats.get("iter_count", -1)),
                "solve_s": stats["solve_s"],
                "cpu_s": stats["cpu_s"],
                "inertia_corrections": inertia_corrections(stats),
            }
        )
        ok = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
        if not ok:
            break
    stats["stages"] = summaries
    stats["solve_s"] = sum(x["solve_s"] for x in summaries)
    stats["iter_count"] = sum(x["iterations"] for x in summaries)
    if len(summaries) < len(plan):
        last = summaries[-1]
        stats["return_status"] = (
            f"homotopy stopped at stage {len(summaries)} (s = {last['s']}): {last['status']}"
        )
        stats["success"] = False
    return w, stats, build


def node_trajectory(tr: Transcription, nodes: Guess) -> Trajectory:
    """SI trajectory through every node (collocation points and interval starts)."""
    m, p = tr.model, tr.p
    times = tr.node_times(nodes.T)
    taus, xs, vs = [], [], []
    for k in range(tr.N):
        for j in range(tr.d + 1):
            taus.append(times[k, j])
            xs.append(nodes.X[k, :, j])
            vs.append(nodes.V[k])
    taus.append(nodes.T)
    xs.append(nodes.XN)
    vs.append(nodes.V[-1])
    tau = np.asarray(taus)
    X = np.asarray(xs)
    Vd = np.asarray(vs)
    zs = ca.SX.sym("z", tr.nz)
    vsym = ca.SX.sym("v", tr.nv)
    ufun = ca.Function("u", [zs, vsym], [tr.chains.controls(zs, vsym)])
    n = len(tau)
    U = np.asarray(ufun.map(n)(X[:, tr.ny :].T, Vd.T)).T.reshape(n, -1)
    outs = m.output_function.map(n)(tau, X[:, : tr.ny].T, U.T, np.tile(p, (n, 1)).T)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    signals, units, desc = {}, {}, {}
    for j, v in enumerate(m.states):
        signals[v.name] = X[:, j] * tr.si(v.quantity)
        units[v.name], desc[v.name] = v.unit, v.description
    for j, v in enumerate(m.controls):
        signals[v.name] = U[:, j] * tr.si(v.quantity)
        units[v.name], desc[v.name] = v.unit, v.description
    for v, arr in zip(m.outputs, outs, strict=True):
        a = np.asarray(arr).T.reshape(n, v.size) * tr.si(v.quantity)
        signals[v.name] = a[:, 0] if v.size == 1 else a
        units[v.name], desc[v.name] = v.unit, v.description
    outputs_si = {v.name: signals[v.name] for v in m.outputs}
    return Trajectory(
        tau=tau,
        y=X,
        state_names=tr.state_names,
        time_scale=tr.time_scale,
        signals=signals,
        units=units,
        descriptions=desc,
        status="completed",
        message="optimal-control solution at the collocation nodes",
        warnings=physical_warnings(outputs_si, X, tau * tr.time_scale, slack=False),
    )


def interval_dae(tr: Transcription) -> dict[str, ca.SX]:
    """The augmented ODE (model states, then control chains) of ``tr`` as a CasADi DAE
    over one interval: parameters ``[decisions, interval start time]``, time from the
    interval's start."""
    x = ca.SX.sym("x", tr.nx)
    pv = ca.SX.sym("pv", tr.nv + 1)
    t = ca.SX.sym("t")
    y, z = x[: tr.ny], x[tr.ny :]
    v = pv[: tr.nv]
    u = tr.chains.controls(z, v)
    ode = ca.vertcat(tr.model.ode(pv[tr.nv] + t, y, u, tr.p), tr.chains.derivatives(z, v))
    return {"x": x, "p": pv, "t": t, "ode": ode}


def integrator_options(rtol: float = 1e-10, atol: float = 1e-12) -> dict[str, Any]:
    """CVODES options of the re-simulations."""
    return {"abstol": atol, "reltol": rtol, "max_num_steps": 100000, "linear_solver": "csparse"}


def resimulate(
    tr: Transcription, nodes: Guess, rtol: float = 1e-10, atol: float = 1e-12, *, restart: bool = False
) -> tuple[float, np.ndarray]:
    """Integrate the model with the optimal piecewise-constant decisions; returns the
    max relative mismatch at the interval ends and the integrated interval-end states
    ``(N + 1, nx)``.

    ``restart=False`` flies the whole horizon open loop from the optimal initial state
    (on an unstable orbit this measures the orbit's instability as much as the
    discretisation); ``restart=True`` restarts every interval from its collocation node
    and so measures the discretisation error alone. The mismatch of each state is
    divided by :func:`state_scales`.
    """
    dae = interval_dae(tr)
    starts = nodes.T * np.concatenate([[0.0], np.cumsum(tr.fractions)[:-1]])
    opts = integrator_options(rtol, atol)
    cache: dict[float, ca.Function] = {}
    ref = np.vstack([nodes.X[:, :, 0], nodes.XN[None, :]])
    xk = nodes.X[0, :, 0].copy()
    ends = [xk.copy()]
    for k in range(tr.N):
        hk = float(nodes.T * tr.fractions[k])
        key = round(hk, 12)
        if key not in cache:
            cache[key] = ca.integrator("resim", "cvodes", dae, 0.0, hk, opts)
        start = ref[k] if restart else xk
        xk = np.asarray(cache[key](x0=start, p=np.append(nodes.V[k], starts[k]))["xf"]).ravel()
        ends.append(xk.copy())
    ends = np.asarray(ends)
    err = np.max(np.abs(ends - ref) / state_scales(tr, ref))
    return float(err), ends


def state_scales(tr: Transcription, ref: np.ndarray) -> np.ndarray:
    """Scale of each state for relative errors: the largest magnitude reached by any
    state of the same physical quantity (angles together, angular rates together...),
    so a state that hardly moves is judged against its kind, not against itself."""
    peak = np.max(np.abs(ref), axis=0)
    quantities = [tr.state_quantity(n) for n in tr.state_names]
    group = {q: max(peak[i] for i, qq in enumerate(quantities) if qq == q) for q in set(quantities)}
    return np.array([max(group[q], 1e-12) for q in quantities])


def interval_mismatch(tr: Transcription, nodes: Guess, ends: np.ndarray) -> np.ndarray:
    """Max relative mismatch (:func:`state_scales`) of each interval's end, shape ``(N,)``,
    from the interval-end states ``ends`` of :func:`resimulate` with ``restart=True``."""
    ref = np.vstack([nodes.X[:, :, 0], nodes.XN[None, :]])
    return np.max(np.abs(ends - ref) / state_scales(tr, ref), axis=1)[1:]


def solve(
    tr: Transcription,
    guess: Guess,
    *,
    resimulation: bool | str = True,
    multipliers: tuple[np.ndarray, np.ndarray] | None = None,
) -> OcpSolution:
    """Solve, re-simulate and package the result (never raises on a failed solve:
    ``success`` is false and the last iterate and worst violations are kept).

    ``resimulation``: ``True`` checks interval by interval and over the whole horizon,
    ``"intervals"`` interval by interval only (``resimulation_error`` stays ``nan``),
    ``False`` neither. ``multipliers``: warm start from them instead of running the
    homotopy (see :func:`solve_transcription`)."""
    w, stats, build = solve_transcription(tr, guess, multipliers=multipliers)
    nodes = tr.unpack(w)
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
    if status.startswith("homotopy stopped"):
        success = False
    terms = np.asarray(tr.term_function(w)).ravel().tolist()
    viol = tr.violations(stats["g"])
    err = local = float("nan")
    per_interval = None
    if resimulation:
        try:
            local, ends = resimulate(tr, nodes, restart=True)
            per_interval = interval_mismatch(tr, nodes, ends)
            if resimulation != "intervals":
                err, _ = resimulate(tr, nodes)
        except RuntimeError as exc:
            raise_if_interrupted(exc)  # Ctrl-C inside CVODES: not a failure
            err = local = float("inf")
    info = {
        **tr.size,
        "iterations": int(stats.get("iter_count", -1)),
        "build_s": build,
        "solve_s": stats["solve_s"],
        "t_wall_total": stats.get("t_wall_total"),
        "stages": stats.get("stages", []),
    }
    return OcpSolution(
        success=success,
        status=status,
        objective=terms[0] if terms else float("nan"),
        terms=terms,
        cost=stats["f"],
        period=nodes.T * tr.time_scale,
        nodes=nodes,
        trajectory=node_trajectory(tr, nodes),
        resimulation_error=err,
        interval_error=local,
        interval_errors=per_interval,
        violations=viol,
        stats=info,
        multipliers=stats.get("multipliers"),
        transcription=tr,
    )
