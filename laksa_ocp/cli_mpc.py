"""Command-line pieces of ``simulate --law FOLDER --feedback mpc``: fly a saved optimal
law with the tracking NMPC (:mod:`laksa_ocp.ocp.mpc`).

The controller keeps the nominal model the solution was computed with; ``--set`` and
``--wind`` change the plant only. It enforces the problem's declared bounds (decisions
hard, states and outputs softened) and, with ``--peak-limit F``, every decision within
``F`` times its largest optimal magnitude. Besides ``trajectory.npz`` and
``summary.json`` the run writes ``mpc_steps.csv``: time, status, fallback, solve time
and applied decisions of every sampling instant.
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import checks
from .exceptions import LaksaError


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got '{text}'")
    return value


def _positive(text: str) -> float:
    try:
        return checks.positive_number("value", float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got '{text}'") from None


def _unit_interval(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got '{text}'")
    return value


def add_mpc_arguments(g: argparse._ArgumentGroup) -> None:
    """Options of ``--feedback mpc`` (and ``--peak-limit``, which clipped TV-LQR uses too)."""
    from .ocp.mpc import QP_SOLVERS

    g.add_argument(
        "--horizon", type=_positive_int, default=None, help="NMPC horizon N in samples (default 10)"
    )
    g.add_argument(
        "--ts", type=_positive, default=None, help="NMPC sample time [s] (default: 1/64 of the period)"
    )
    g.add_argument(
        "--qp-solver", choices=QP_SOLVERS, default=None, help="QP solver of the NMPC (default hpipm)"
    )
    g.add_argument(
        "--disturbance-gain",
        type=_unit_interval,
        default=None,
        metavar="A",
        help="NMPC's sample disturbance estimate, 0..1 (default 1; 0 off: better under gusts)",
    )
    g.add_argument(
        "--peak-limit",
        type=_positive,
        default=None,
        metavar="F",
        help="limit every decision to F times its largest optimal magnitude (NMPC: a constraint; "
        "with --saturate: the clip of the open-loop or TV-LQR decisions)",
    )


def check_mpc_arguments(args: argparse.Namespace) -> None:
    """Refuse the NMPC options without ``--feedback mpc`` and ``--peak-limit`` where it
    would change nothing; check the NMPC options (before any work)."""
    if args.feedback == "mpc":
        mpc_options(args)
    else:
        given = [
            f"--{k.replace('_', '-')}"
            for k in ("horizon", "ts", "qp_solver", "disturbance_gain")
            if getattr(args, k) is not None
        ]
        if given:
            raise LaksaError(
                f"{', '.join(given)}: options of --feedback mpc (feedback here: {args.feedback})"
            )
        if args.peak_limit is not None and not args.saturate:
            raise LaksaError(
                "--peak-limit limits the applied decisions: give it with --saturate or --feedback mpc"
            )


def peak_limits(orbit: Any, limits: tuple[np.ndarray, np.ndarray] | None, factor: float | None):
    """``limits`` intersected with ``+-factor`` times each decision's optimal peak
    (``factor`` ``None``: ``limits`` unchanged)."""
    if factor is None:
        return limits
    peak = np.max(np.abs(orbit.nodes.V), axis=0)
    lo, hi = (np.full(peak.shape, -np.inf), np.full(peak.shape, np.inf)) if limits is None else limits
    return np.maximum(lo, -factor * peak), np.minimum(hi, factor * peak)


def mpc_options(args: argparse.Namespace):
    """:class:`~laksa_ocp.ocp.mpc.MpcOptions` from the command line."""
    from .ocp.mpc import MpcOptions
    from .ocp.tvlqr import LqrOptions

    weights = {}
    if getattr(args, "state_weight", None) is not None:
        weights["state_weight"] = args.state_weight
    if getattr(args, "input_weight", None) is not None:
        weights["input_weight"] = args.input_weight
    kw: dict[str, Any] = {"weights": LqrOptions(**weights)}
    if args.horizon is not None:
        kw["horizon"] = args.horizon
    if args.ts is not None:
        kw["sample_time"] = args.ts
    if args.qp_solver is not None:
        kw["qp_solver"] = args.qp_solver
    if getattr(args, "disturbance_gain", None) is not None:
        kw["disturbance_gain"] = args.disturbance_gain
    try:
        return MpcOptions(**kw)
    except ValueError as exc:
        raise LaksaError(f"NMPC options: {exc}") from None


def fly_mpc(
    args: argparse.Namespace,
    prob: Any,
    orbit: Any,
    limits: tuple[np.ndarray, np.ndarray] | None,
    parameters: dict[str, float],
    end: float,
    out: Path,
) -> int:
    """Fly the saved law with the NMPC and write its results (``simulate_law``'s
    ``--feedback mpc`` branch)."""
    from .cli_common import print_warnings, trajectory_summary, write_trajectory_run
    from .ocp.flight import FlightOptions
    from .ocp.mpc import TrackingMpc
    from .ocp.mpc_flight import mpc_run
    from .output import StagedFolder

    options = mpc_options(args)
    bounds = prob.ocp.spec.bounds if prob.ocp is not None else ()
    t0 = time.perf_counter()
    controller = TrackingMpc(orbit, options, bounds, limits)
    print(
        f"  NMPC: N = {controller.N} samples of {controller.sample_time:.4g} s, {options.qp_solver} QPs, "
        f"{controller.constraints.n_margins} softened constraint(s); terminal cost periodic to "
        f"{controller.riccati_change:.1e}; built in {time.perf_counter() - t0:.2f} s"
    )
    opts = FlightOptions(rtol=prob.sim_options.rtol, atol=prob.sim_options.atol)
    rep = mpc_run(controller, wind=args.wind, parameters=parameters, options=opts, end=end)
    traj = rep.trajectory
    cpu, wall = rep.solve_cpu_s, rep.solve_wall_s
    worst = rep.worst_violation
    summary = {
        "problem": prob.name,
        "law": str(Path(args.law).resolve()),
        "feedback": "mpc",
        "horizon": controller.N,
        "sample_time_s": controller.sample_time,
        "qp_solver": options.qp_solver,
        "disturbance_gain": options.disturbance_gain,
        "plant": rep.perturbation,
        **trajectory_summary(traj, rep.wall_s),
        "periods": rep.periods,
        "steps": len(rep.steps),
        "failed_steps": len(rep.failed_steps),
        "cpu_time_s": rep.cpu_s,
        "solve_cpu_ms": {"mean": 1e3 * float(np.mean(cpu)), "max": 1e3 * float(np.max(cpu))},
        "solve_wall_ms": {"mean": 1e3 * float(np.mean(wall)), "max": 1e3 * float(np.max(wall))},
        "rms_tracking_error": rep.rms_error,
        "max_tracking_error": rep.max_error,
        "rms_by_state": rep.rms_by_state,
        "mean_objective": rep.mean_objective,
        "ocp_objective": rep.ocp_objective,
        "worst_violation": None
        if worst is None
        else {"bound": worst.label, "si": worst.worst, "relative": worst.relative, "tau": worst.tau},
    }
    print(rep.summary())
    print_warnings(traj.warnings)
    with StagedFolder(out) as staged:
        _write_steps(staged.path / "mpc_steps.csv", rep, controller)
        return write_trajectory_run(args, prob, traj, summary, staged)


def _write_steps(path: Path, rep: Any, controller: Any) -> None:
    """One row per sampling instant: time, status, fallback, timing, decisions (SI)."""
    orbit = controller.orbit
    names = [orbit.chains.decision_names[i] for i in orbit.free_decisions]
    si = [orbit.model.si_factor(orbit.chains.quantity(n), orbit.p) for n in names]
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t_s", "status", "fallback", "cpu_ms", "wall_ms", "qp_iterations", "max_slack", *names])
        for s in rep.steps:
            w.writerow(
                [
                    f"{s.tau * orbit.time_scale:.6g}",
                    s.status,
                    s.fallback or "",
                    f"{1e3 * s.cpu_s:.4g}",
                    f"{1e3 * s.wall_s:.4g}",
                    s.qp_iterations,
                    f"{s.max_slack:.4g}",
                    *(f"{v * f:.6g}" for v, f in zip(s.decision, si, strict=True)),
                ]
            )
