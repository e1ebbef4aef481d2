"""Command line: ``laksa-ocp {list,info,trim,stability,simulate,periodic,optimize,floquet,report}``.

Examples::

    laksa-ocp trim kite_surf
    laksa-ocp simulate kite_surf/pull_up --out results/pull_up
    laksa-ocp optimize kite_surf/optimal_steering --out results/steering
    laksa-ocp simulate kite_surf/optimal_steering --law results/steering --feedback lqr --periods 10
    laksa-ocp floquet results/steering
    laksa-ocp report results/pull_up --animate
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .cli_law import add_floquet_parser, add_law_arguments
from .cli_report import add_report_arguments, add_report_parser, write_run_outputs
from .exceptions import LaksaError
from .plotting import write_plots
from .problems import Problem, load_problem
from .resources import bundled_problems


def _apply_sets(prob: Problem, sets: list[str]) -> Problem:
    """Apply ``--set table.key=value`` overrides (value in the schema's SI unit)."""
    if not sets:
        return prob
    changes = {}
    for item in sets:
        if "=" not in item:
            raise LaksaError(f"--set expects key=value, got '{item}'")
        k, v = item.split("=", 1)
        try:
            changes[k.strip()] = float(v)
        except ValueError:
            raise LaksaError(f"--set {k}: '{v}' is not a number") from None
    prob.parameters = prob.parameters.replace(changes, source=f"{prob.parameters.source} with --set")
    return prob


def _progress_printer(label: str):
    state = {"last": -1}

    def show(frac: float) -> None:
        pct = int(frac * 100)
        if pct // 10 != state["last"] // 10:
            state["last"] = pct
            print(f"  {label}: {pct:3d} %", flush=True)

    return show


def cmd_list(args: argparse.Namespace) -> int:
    from .dynamics import MODELS

    print("Models:   " + ", ".join(sorted(MODELS)))
    print("Problems: " + ", ".join(bundled_problems()))
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    prob = load_problem(args.target)
    m = prob.model
    print(f"Model {m.name}: {m.n_states} states, {m.n_controls} controls, {m.n_parameters} parameters")
    print(f"  source: {m.citation}")
    print("States (LAKSA order):")
    for v in prob.system.model.states:
        print(f"  {v.name:<16s} [{v.unit}] {v.description}")
    for name in prob.law.state_names:
        print(f"  {name:<16s} control-law state")
    print("Controls:")
    for v in m.controls:
        print(f"  {v.name:<20s} [{v.unit}] {v.description}")
    print("Outputs: " + ", ".join(m.output_names))
    print("Options: " + ", ".join(f"{k}={v}" for k, v in m.options.items()))
    return 0


def cmd_trim(args: argparse.Namespace) -> int:
    prob = _apply_sets(load_problem(args.target), args.set)
    t0 = time.perf_counter()
    eq = prob.equilibrium(laksa_quirk=args.laksa_quirk or None)
    dt = time.perf_counter() - t0
    print(f"Problem {prob.name} (model {prob.model.name}), parameters from {prob.parameters.source}")
    print(eq.summary())
    print(f"(equilibrium + eigenvalues: {dt:.3f} s)")
    if args.json:
        out = {
            "problem": prob.name,
            "state_names": eq.state_names,
            "y": eq.y.tolist(),
            "residual": eq.residual,
            "eigenvalues_re": eq.eigenvalues.real.tolist(),
            "eigenvalues_im": eq.eigenvalues.imag.tolist(),
            "stable": eq.stable,
            "outputs": {k: np.asarray(v).tolist() for k, v in eq.outputs.items()},
            "units": eq.units,
        }
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    if getattr(args, "law", None):
        from .cli_law import simulate_law

        return simulate_law(args)
    prob = _apply_sets(load_problem(args.target), args.set)
    out = Path(args.out or Path("laksa_output") / prob.name.replace("/", "_"))
    out.mkdir(parents=True, exist_ok=True)
    print(f"Simulating {prob.name} (model {prob.model.name}) to tau = {args.end or prob.tau_end:g}")
    t0 = time.perf_counter()
    traj = prob.simulate(end=args.end, progress=_progress_printer("integration"))
    wall = time.perf_counter() - t0
    traj.save(out / "trajectory.npz")
    summary = {
        "problem": prob.name,
        "status": traj.status,
        "message": traj.message,
        "t_end_s": float(traj.t[-1]),
        "tau_end": float(traj.tau[-1]),
        "samples": len(traj),
        "wall_time_s": wall,
        "real_time_factor": float(traj.t[-1] - traj.t[0]) / wall,
        "final_state": dict(zip(traj.state_names, traj.y[-1].tolist(), strict=True)),
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(f"  {traj.status}: {traj.message}")
    print(
        f"  {len(traj)} samples, t = {traj.t[-1]:.3f} s in {wall:.2f} s wall "
        f"(real-time factor {summary['real_time_factor']:.1f})"
    )
    if not args.no_plots:
        write_plots(prob.plots, traj, out)
    write_run_outputs(args, traj, summary, out, prob.plots)
    print(f"Results written to {out.resolve()} (trajectory.npz: SI signals, named; summary.json)")
    return 0 if traj.completed else 3


def cmd_periodic(args: argparse.Namespace) -> int:
    from .periodic import orbit_state_si

    prob = _apply_sets(load_problem(args.target), args.set)
    print(f"Periodic orbit of {prob.name} (model {prob.model.name}), shooting from its initial state")
    orbit = prob.periodic_orbit(with_trajectory=bool(args.json))
    print(orbit.summary(orbit_state_si(prob.system, prob.p, orbit.x0)))
    mono = orbit.timings.get("monodromy", [])
    print(f"({len(mono)} monodromy evaluation(s), {orbit.timings.get('total', 0.0):.2f} s in total)")
    if args.json:
        fl = orbit.floquet
        out = {
            "problem": prob.name,
            "status": orbit.status,
            "period_tau": orbit.period,
            "period_s": orbit.period_s,
            "error": orbit.error,
            "initial_error": orbit.initial_error,
            "iterations": orbit.iterations,
            "state_names": orbit.state_names,
            "x0": orbit.x0.tolist(),
            "multipliers_re": [] if fl is None else fl.multipliers.real.tolist(),
            "multipliers_im": [] if fl is None else fl.multipliers.imag.tolist(),
            "stable": None if fl is None else fl.stable,
        }
        Path(args.json).write_text(json.dumps(out, indent=1))
        print(f"wrote {args.json}")
    return 0 if orbit.converged else 3


def cmd_optimize(args: argparse.Namespace) -> int:
    prob = _apply_sets(load_problem(args.target), args.set)
    if prob.ocp is None:
        raise LaksaError(f"problem '{prob.name}' has no [ocp] section ({prob.file})")
    out = Path(args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_ocp"))
    grid = prob.ocp.spec.collocation
    print(
        f"Optimal control of {prob.name} (model {prob.model.name}): "
        f"{args.intervals or grid.intervals} intervals, degree {args.degree or grid.degree} ({grid.scheme})"
    )
    refinement = prob.ocp.spec.refinement
    passes = refinement.passes if args.refine is None else args.refine
    if passes:
        print(f"  then up to {passes} mesh refinement passes to a {refinement.tolerance:g} interval mismatch")
    sol = prob.solve(
        intervals=args.intervals,
        degree=args.degree,
        print_level=5 if args.verbose else 0,
        refine=args.refine,
    )
    print(sol.summary())
    for st in sol.stats.get("stages", []):
        grid = f" [{st['intervals']} intervals]" if "intervals" in st else ""
        what = f"refinement pass {st['pass']}" if st.get("pass") else f"homotopy s = {st['s']:g}"
        print(
            f"  {what}{grid}, horizon {st['horizon']}: {st['status']}, {st['iterations']} iterations, "
            f"{st['solve_s']:.2f} s"
        )
    for spec_term, value in zip(prob.ocp.spec.objective, sol.terms, strict=True):
        print(f"  term {spec_term.kind} ({spec_term.sense}): {value:.6g}")
    sol.save(out)
    if not args.no_plots:
        write_plots(prob.plots, sol.trajectory, out)
    write_run_outputs(args, sol.trajectory, json.loads((out / "summary.json").read_text()), out, prob.plots)
    print(f"Solution written to {out.resolve()} (trajectory.npz, nodes.npz, summary.json)")
    return 0 if sol.success else 3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="laksa-ocp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list bundled models and problems").set_defaults(func=cmd_list)
    p = sub.add_parser("info", help="states, controls, outputs of a model or problem")
    p.add_argument("target")
    p.set_defaults(func=cmd_info)
    for name, helptext in (("trim", "equilibrium and modes"), ("stability", "equilibrium and modes")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("target", help="model name (e.g. kite_surf), bundled problem or TOML path")
        p.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a parameter (SI unit of the schema), e.g. environment.wind_speed=8",
        )
        p.add_argument(
            "--laksa-quirk",
            action="store_true",
            help="keep the law's control rates at t = 0 as LAKSA's equilibrium finder does",
        )
        p.add_argument("--json", help="also write the equilibrium to this JSON file")
        p.set_defaults(func=cmd_trim)
    p = sub.add_parser("simulate", help="integrate a problem, write results and plots")
    p.add_argument("target", help="bundled problem (e.g. kite_surf/pull_up) or TOML path")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>)")
    p.add_argument("--end", type=float, help="end time (dimensionless tau), overrides the problem")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--no-plots", action="store_true")
    add_report_arguments(p)
    add_law_arguments(p)
    p.set_defaults(func=cmd_simulate)
    add_floquet_parser(sub)
    p = sub.add_parser("periodic", help="periodic orbit (Newton shooting) and its Floquet multipliers")
    p.add_argument("target", help="bundled problem (e.g. kite_flex/steering) or TOML path")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--json", help="also write the orbit's initial state and multipliers to this JSON file")
    p.set_defaults(func=cmd_periodic)
    p = sub.add_parser("optimize", help="solve a problem's [ocp] optimal-control problem")
    p.add_argument("target", help="bundled problem (e.g. kite_surf/optimal_steering) or TOML path")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>_ocp)")
    p.add_argument("--intervals", type=int, help="collocation intervals (overrides the problem)")
    p.add_argument("--degree", type=int, help="collocation degree (overrides the problem)")
    p.add_argument(
        "--refine", type=int, help="mesh refinement passes (overrides [ocp.refinement] passes; 0: none)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    p.add_argument("--no-plots", action="store_true")
    add_report_arguments(p)
    p.set_defaults(func=cmd_optimize)
    add_report_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except LaksaError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
