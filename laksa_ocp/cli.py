"""Command line: ``laksa-ocp COMMAND`` (list, info, trim, stability, simulate, periodic, optimize,
floquet, report, branch, identify, power-curve, montecarlo, equilibria).

Examples::

    laksa-ocp trim kite_surf
    laksa-ocp simulate kite_surf/pull_up --out results/pull_up
    laksa-ocp optimize kite_surf/optimal_steering --out results/steering
    laksa-ocp simulate kite_surf/optimal_steering --law results/steering --feedback lqr --periods 10
    laksa-ocp floquet results/steering
    laksa-ocp montecarlo results/steering --runs 200 --set-dist aero.Czalpha=normal:-3.0,0.2 --workers 2
    laksa-ocp report results/pull_up --animate
    laksa-ocp branch kite_surf --param environment.wind_speed=3:15 --csv wind.csv
    laksa-ocp power-curve kite_flex/pumping_cycle --wind 6:10:1 --out results/power_curve
    laksa-ocp equilibria kite_surf/pull_up --grid environment.wind_speed=6:12:4 --workers 2
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import checks, interrupts
from .cli_branch import add_branch_parser
from .cli_common import (
    EXIT_FAILED,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_OK,
    add_shared_options,
    arg_type,
    trajectory_summary,
    write_trajectory_run,
)
from .cli_common import apply_sets as _apply_sets
from .cli_common import finish as _finish
from .cli_common import plots as _plots
from .cli_common import print_warnings as _print_warnings
from .cli_common import write_json_result as _write_json_result
from .cli_equilibria import add_equilibria_parser
from .cli_identify import add_csv_arguments, add_identify_parser, check_csv_path, write_csv_if_asked
from .cli_law import add_floquet_parser, add_law_arguments, simulate_law
from .cli_montecarlo import add_montecarlo_parser
from .cli_power_curve import add_power_curve_parser
from .cli_report import add_report_arguments, add_report_parser, write_run_outputs
from .exceptions import ConvergenceError, LaksaError, SimulationError
from .ocp.monitor import progress_lines
from .ocp.multistart import MAX_STARTS
from .output import StagedFolder, check_output_file, check_output_folder
from .periodic import orbit_state_si
from .problems import load_problem
from .registry import MODELS
from .resources import bundled_problems

EPILOG = """exit codes:
  0    success
  2    bad input (a flag, a problem file, a parameter, an output path, a saved
       result): one line names it and the allowed range; nothing is computed
  3    the computation failed (no convergence, integration stopped early) or its
       result is physically impossible (compressive or slack lines, the vehicle at
       or below the ground, non-finite numbers); the partial result goes to
       <out>.failed/ (a --json file to <name>.failed.json) and a good result
       already there is kept
  130  interrupted (Ctrl-C): nothing is written
  1    internal error (a bug): rerun with --debug to see the traceback

Results are written to a temporary folder beside --out and renamed into place
only when complete; JSON files are strict JSON (non-finite numbers are null,
listed under "non_finite")."""


class _Parser(argparse.ArgumentParser):
    """Argument errors in one line (flag, value, allowed range), exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {message} (see {self.prog} -h)", file=sys.stderr)
        sys.exit(EXIT_INPUT)


POSITIVE = arg_type(checks.positive_number)


def _progress_printer(label: str):
    state = {"last": -1}

    def show(frac: float) -> None:
        pct = int(frac * 100)
        if pct // 10 != state["last"] // 10:
            state["last"] = pct
            print(f"  {label}: {pct:3d} %", flush=True)

    return show


def cmd_list(args: argparse.Namespace) -> int:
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
    json_path = check_output_file(args.json) if args.json else None
    prob = _apply_sets(load_problem(args.target), args.set)
    t0 = time.perf_counter()
    eq = prob.equilibrium(laksa_quirk=args.laksa_quirk or None)
    dt = time.perf_counter() - t0
    print(f"Problem {prob.name} (model {prob.model.name}), parameters from {prob.parameters.source}")
    print(eq.summary())
    print(f"(equilibrium + eigenvalues: {dt:.3f} s)")
    if json_path:
        out = {
            "problem": prob.name,
            "status": eq.status,
            "warnings": eq.warnings,
            "state_names": eq.state_names,
            "y": eq.y.tolist(),
            "residual": eq.residual,
            "eigenvalues_re": eq.eigenvalues.real.tolist(),
            "eigenvalues_im": eq.eigenvalues.imag.tolist(),
            "stable": eq.stable,
            "outputs": {k: np.asarray(v).tolist() for k, v in eq.outputs.items()},
            "units": eq.units,
        }
        _write_json_result(json_path, out, not eq.warnings)
    return EXIT_FAILED if eq.warnings else EXIT_OK


def cmd_simulate(args: argparse.Namespace) -> int:
    if getattr(args, "law", None):
        if getattr(args, "csv", None):
            raise LaksaError(
                "--csv: flight data of a flight with --law is not written (its trajectory goes to "
                "the output folder); use --csv without --law"
            )
        return simulate_law(args)
    prob = load_problem(args.target)
    out = check_output_folder(args.out or Path("laksa_output") / prob.name.replace("/", "_"))
    check_csv_path(args)
    prob = _apply_sets(prob, args.set)
    try:
        grid = prob.tau_grid(args.end)
    except checks.ArgumentError as exc:
        raise exc.renamed("--end") from None
    print(f"Simulating {prob.name} (model {prob.model.name}) to tau = {grid[-1]:g}")
    t0 = time.perf_counter()
    options = replace(prob.sim_options, max_wall_time=args.time_limit)
    traj = prob.simulate(end=args.end, options=options, progress=_progress_printer("integration"))
    wall = time.perf_counter() - t0
    write_csv_if_asked(args, traj)
    summary = {"problem": prob.name, **trajectory_summary(traj, wall)}
    print(f"  {traj.status}: {traj.message}")
    print(
        f"  {len(traj)} samples, t = {traj.t[-1]:.3f} s in {wall:.2f} s wall "
        f"(real-time factor {summary['real_time_factor']:.1f})"
    )
    _print_warnings(traj.warnings)
    with StagedFolder(out) as staged:
        return write_trajectory_run(args, prob, traj, summary, staged)


def cmd_periodic(args: argparse.Namespace) -> int:
    json_path = check_output_file(args.json) if args.json else None
    prob = _apply_sets(load_problem(args.target), args.set)
    print(f"Periodic orbit of {prob.name} (model {prob.model.name}), shooting from its initial state")
    orbit = prob.periodic_orbit(with_trajectory=bool(args.json))
    print(orbit.summary(orbit_state_si(prob.system, prob.p, orbit.x0)))
    mono = orbit.timings.get("monodromy", [])
    print(f"({len(mono)} monodromy evaluation(s), {orbit.timings.get('total', 0.0):.2f} s in total)")
    if json_path:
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
        _write_json_result(json_path, out, orbit.converged)
    return EXIT_OK if orbit.converged else EXIT_FAILED


def cmd_optimize(args: argparse.Namespace) -> int:
    prob = load_problem(args.target)
    if prob.ocp is None:
        raise LaksaError(f"problem '{prob.name}' has no [ocp] section ({prob.file})")
    out = check_output_folder(args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_ocp"))
    prob = _apply_sets(prob, args.set)
    grid = prob.ocp.spec.collocation
    print(
        f"Optimal control of {prob.name} (model {prob.model.name}): "
        f"{args.intervals or grid.intervals} intervals, degree {args.degree or grid.degree} ({grid.scheme})"
    )
    refinement = prob.ocp.spec.refinement
    passes = refinement.passes if args.refine is None else args.refine
    if passes:
        print(f"  then up to {passes} mesh refinement passes to a {refinement.tolerance:g} interval mismatch")
    with progress_lines(None if args.verbose else PROGRESS_EVERY):
        sol = prob.solve(
            intervals=args.intervals,
            degree=args.degree,
            print_level=5 if args.verbose else 0,
            refine=args.refine,
            jobs=args.jobs,
        )
    print(sol.summary())
    for st in sol.stats.get("stages", []):
        grid = f" [{st['intervals']} intervals]" if "intervals" in st else ""
        what = f"refinement pass {st['pass']}" if st.get("pass") else f"homotopy s = {st['s']:g}"
        print(
            f"  {what}{grid}, horizon {st['horizon']}: {st['status']}, {st['iterations']} iterations, "
            f"{st['solve_s']:.2f} s"
        )
    if "multistart" in sol.stats:
        print(multistart_line(sol.stats["multistart"]))
    for spec_term, value in zip(prob.ocp.spec.objective, sol.terms, strict=True):
        print(f"  term {spec_term.kind} ({spec_term.sense}): {value:.6g}")
    with StagedFolder(out) as staged:
        sol.write_files(staged.path)
        plots = [] if args.no_plots else _plots(prob.plots, sol.trajectory, staged)
        summary = json.loads((staged.path / "summary.json").read_text())
        files = write_run_outputs(args, sol.trajectory, summary, staged.path, prob.plots)
        return _finish(staged, sol.good, "Solution (trajectory.npz, nodes.npz, summary.json)", plots, files)


def multistart_line(record: dict) -> str:
    """One line on the starts of ``[ocp.multistart]`` (``stats["multistart"]``): their
    objectives where they were compared, and the start kept."""
    starts = record["starts"]
    found = ", ".join(f"{s['objective']:.6g}" if s["success"] else f"failed ({s['status']})" for s in starts)
    where, kept = record["compared_on_intervals"], record["kept"]
    line = f"  multistart: {len(starts)} starts on {where} intervals (objectives {found}); start {kept} kept"
    if "cpu_s" in record:
        n = record.get("processes", 1)
        how = f"{n} processes" if n > 1 else "one process"
        line += f"; {how}, {record['cpu_s']:.1f} s CPU in all, {record['wall_s']:.1f} s wall"
    return line


#: seconds between IPOPT progress lines when ``--verbose`` is off
PROGRESS_EVERY = 5.0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="laksa-ocp",
        description=__doc__.splitlines()[0],
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    debug = _Parser(add_help=False)
    debug.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _sub_add = sub.add_parser

    def add_parser(name, **kw):
        kw.setdefault("epilog", EPILOG)
        kw.setdefault("formatter_class", argparse.RawDescriptionHelpFormatter)
        return _sub_add(name, parents=[debug], **kw)

    sub.add_parser = add_parser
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
    p.add_argument("--end", type=POSITIVE, help="end time (dimensionless tau, > 0), overrides the problem")
    p.add_argument(
        "--time-limit",
        type=POSITIVE,
        metavar="SECONDS",
        help="stop the integration after this wall-clock time (status time_limit, exit 3)",
    )
    add_shared_options(p, "--set", "--no-plots")
    add_report_arguments(p)
    add_law_arguments(p)
    add_csv_arguments(p)
    p.set_defaults(func=cmd_simulate)
    add_floquet_parser(sub)
    p = sub.add_parser("periodic", help="periodic orbit (Newton shooting) and its Floquet multipliers")
    p.add_argument("target", help="bundled problem (e.g. kite_flex/steering) or TOML path")
    add_shared_options(p, "--set")
    p.add_argument("--json", help="also write the orbit's initial state and multipliers to this JSON file")
    p.set_defaults(func=cmd_periodic)
    p = sub.add_parser("optimize", help="solve a problem's [ocp] optimal-control problem")
    p.add_argument("target", help="bundled problem (e.g. kite_surf/optimal_steering) or TOML path")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>_ocp)")
    add_shared_options(p, "--intervals", "--degree", "--refine", "--set")
    p.add_argument(
        "--jobs",
        type=arg_type(checks.integer, 1, MAX_STARTS),
        help=f"worker processes for the coarse starts of [ocp.multistart], 1..{MAX_STARTS} "
        "(default: its processes, else one per start up to the usable cores; 1: one after the other)",
    )
    p.add_argument(
        "--verbose",
        action="store_true",
        help=f"print IPOPT's iterations (otherwise one progress line every {PROGRESS_EVERY:g} s)",
    )
    add_shared_options(p, "--no-plots")
    add_report_arguments(p)
    p.set_defaults(func=cmd_optimize)
    add_report_parser(sub)
    add_branch_parser(sub)
    add_identify_parser(sub)
    add_power_curve_parser(sub)
    add_montecarlo_parser(sub)
    add_equilibria_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code (see ``EPILOG``)."""
    args = build_parser().parse_args(argv)
    try:
        with interrupts.recorded():  # a Ctrl-C inside CVODES is told from a failure
            return args.func(args)
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ConvergenceError, SimulationError) as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except LaksaError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:
        if args.debug:
            raise
        text = str(exc).strip().splitlines()
        print(
            f"internal error: {type(exc).__name__}: {text[-1] if text else ''} "
            "(a bug; rerun with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
