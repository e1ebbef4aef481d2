"""Solve a transcription with IPOPT, check it by re-simulation, return an
:class:`OcpSolution`."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..results import Trajectory
from .collocation import Guess, Transcription
from .spec import SolverOptions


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
        Max relative state mismatch over the horizon when the optimal decisions are
        re-integrated with CVODES from the optimal initial state (``nan`` if not run).
    violations
        Worst-violated constraints by name at the returned iterate.
    stats
        Solver statistics (iterations, times) and NLP size.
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
    violations: list[tuple[str, float]] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        lines = [
            f"{'converged' if self.success else 'FAILED'}: {self.status}",
            f"  objective {self.objective:.6g}   horizon {self.period:.4f} s",
            f"  NLP {self.stats.get('variables')} variables, {self.stats.get('constraints')} constraints; "
            f"{self.stats.get('iterations')} iterations; build {self.stats.get('build_s', 0):.2f} s, "
            f"solve {self.stats.get('solve_s', 0):.2f} s",
            f"  re-simulation mismatch {self.resimulation_error:.2e}",
        ]
        if self.violations:
            lines.append("  worst violations: " + "; ".join(f"{n} {v:.2e}" for n, v in self.violations))
        return "\n".join(lines)

    def save(self, path: str | Path) -> Path:
        """Save the node trajectory (``.npz``) and a JSON summary beside it."""
        path = Path(path)
        out = self.trajectory.save(path)
        info = {
            "success": self.success,
            "status": self.status,
            "objective": self.objective,
            "terms": self.terms,
            "period_s": self.period,
            "resimulation_error": self.resimulation_error,
            "violations": self.violations,
            "stats": self.stats,
        }
        out.with_suffix(".json").write_text(json.dumps(info, indent=1, default=str))
        return out


def solve_transcription(
    tr: Transcription, guess: Guess, solver: SolverOptions | None = None
) -> tuple[np.ndarray, dict[str, Any], float]:
    """Run IPOPT from ``guess``; returns the iterate, stats and build time."""
    o = solver or tr.spec.solver
    opts = {
        "ipopt.linear_solver": o.linear_solver,
        "ipopt.max_iter": o.max_iter,
        "ipopt.tol": o.tol,
        "ipopt.acceptable_tol": o.acceptable_tol,
        "ipopt.print_level": o.print_level,
        "ipopt.mu_strategy": o.mu_strategy,
        "ipopt.sb": "yes",
        "print_time": False,
        "error_on_fail": False,
        **{f"ipopt.{k}": v for k, v in o.extra.items()},
    }
    t0 = time.perf_counter()
    hess = tr.structured_hessian()
    if hess is not None:
        opts["hess_lag"] = hess
    opts["jac_g"] = tr.structured_jacobian()
    solver_fn = ca.nlpsol("ocp", "ipopt", tr.nlp, opts)
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    res = solver_fn(x0=tr.pack(guess), lbx=tr.lbw, ubx=tr.ubw, lbg=tr.lbg, ubg=tr.ubg)
    stats = dict(solver_fn.stats())
    stats["solve_s"] = time.perf_counter() - t0
    stats["g"] = np.asarray(res["g"]).ravel()
    stats["f"] = float(res["f"])
    return np.asarray(res["x"]).ravel(), stats, build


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
    )


def resimulate(
    tr: Transcription, nodes: Guess, rtol: float = 1e-10, atol: float = 1e-12
) -> tuple[float, np.ndarray]:
    """Integrate the model with the optimal piecewise-constant decisions from the
    optimal initial state; returns the max relative mismatch at the interval ends and
    the integrated interval-end states ``(N + 1, nx)``.

    The mismatch of state ``i`` is divided by ``max(max_t |x_i|, 1e-3 range-floor)``.
    """
    m, p = tr.model, tr.p
    x = ca.SX.sym("x", tr.nx)
    pv = ca.SX.sym("pv", tr.nv + 1)
    t = ca.SX.sym("t")
    y, z = x[: tr.ny], x[tr.ny :]
    v = pv[: tr.nv]
    u = tr.chains.controls(z, v)
    ode = ca.vertcat(m.ode(pv[tr.nv] + t, y, u, p), tr.chains.derivatives(z, v))
    dae = {"x": x, "p": pv, "t": t, "ode": ode}
    starts = nodes.T * np.concatenate([[0.0], np.cumsum(tr.fractions)[:-1]])
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000, "linear_solver": "csparse"}
    cache: dict[float, ca.Function] = {}
    xk = nodes.X[0, :, 0].copy()
    ends = [xk.copy()]
    for k in range(tr.N):
        hk = float(nodes.T * tr.fractions[k])
        key = round(hk, 12)
        if key not in cache:
            cache[key] = ca.integrator("resim", "cvodes", dae, 0.0, hk, opts)
        xk = np.asarray(cache[key](x0=xk, p=np.append(nodes.V[k], starts[k]))["xf"]).ravel()
        ends.append(xk.copy())
    ends = np.asarray(ends)
    ref = np.vstack([nodes.X[:, :, 0], nodes.XN[None, :]])
    scale = np.maximum(np.max(np.abs(ref), axis=0), 1e-3)
    err = np.max(np.abs(ends - ref) / scale)
    return float(err), ends


def solve(tr: Transcription, guess: Guess, *, resimulation: bool = True) -> OcpSolution:
    """Solve, re-simulate and package the result (never raises on a failed solve:
    ``success`` is false and the last iterate and worst violations are kept)."""
    w, stats, build = solve_transcription(tr, guess)
    nodes = tr.unpack(w)
    status = str(stats.get("return_status", "unknown"))
    success = bool(stats.get("success", False)) or status == "Solved_To_Acceptable_Level"
    terms = np.asarray(tr.term_function(w)).ravel().tolist()
    viol = tr.violations(stats["g"])
    err = float("nan")
    if resimulation:
        try:
            err, _ = resimulate(tr, nodes)
        except RuntimeError:
            err = float("inf")
    info = {
        **tr.size,
        "iterations": int(stats.get("iter_count", -1)),
        "build_s": build,
        "solve_s": stats["solve_s"],
        "t_wall_total": stats.get("t_wall_total"),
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
        violations=viol,
        stats=info,
    )
