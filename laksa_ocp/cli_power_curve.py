"""The ``power-curve`` command: optimal cycles over a range of wind speeds.

``laksa-ocp power-curve PROBLEM --wind 4:16:1 [--out DIR]`` solves the problem's
``[ocp]`` from its cold start at its own wind speed, continues the solution through the
requested wind speeds on one parametric NLP (:mod:`laksa_ocp.ocp.power_curve`) and
writes ``power_curve.csv``, ``power_curve.json``, ``power_curve.png`` and each point's
solution (``points/wind_XXX.XX``, flown with ``laksa-ocp simulate PROBLEM --law ...
--set environment.wind_speed=...``). Exit code 3 when a point failed (it is in the
table with its status; the folder goes to ``DIR.failed``).

``--branches K`` splits the wind speeds into K continuation branches, each from its own
start (:mod:`laksa_ocp.ocp.power_curve_branches`); ``--workers N`` runs them on a Dask
LocalCluster of N processes (K defaults to N), ``--scheduler ADDRESS`` on an existing
cluster.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import checks
from .cli_common import add_shared_options, apply_sets, finish, parse_sets
from .cli_montecarlo import _count
from .exceptions import LaksaError
from .ocp.monitor import progress_lines
from .ocp.power_curve import PREDICTORS, WIND, power_curve, tension_at_bound, wind_values
from .ocp.power_curve_branches import branched_power_curve
from .output import StagedFolder, check_output_folder
from .problems import load_problem

#: seconds between IPOPT progress lines
PROGRESS_EVERY = 10.0


def _winds(text: str) -> list[float]:
    try:
        return wind_values(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_power_curve_parser(sub) -> None:
    """The ``power-curve`` subcommand."""
    p = sub.add_parser("power-curve", help="optimal cycles over a range of wind speeds (continuation)")
    p.add_argument(
        "target", help="bundled problem with an [ocp] section (e.g. kite_flex/pumping_cycle) or TOML"
    )
    p.add_argument("--wind", required=True, type=_winds, metavar="START:STOP:STEP", help="wind speeds [m/s]")
    p.add_argument("--param", default=WIND, help=f"the continued parameter (default {WIND})")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>_power_curve)")
    add_shared_options(
        p,
        "--intervals",
        "--refine",
        refine=f"mesh refinement passes of the first solve, 0..{checks.MAX_REFINE_PASSES} "
        "(overrides [ocp.refinement] passes)",
    )
    p.add_argument(
        "--max-step", type=float, help="largest continuation step (default: the grid's spacing, <= 1)"
    )
    p.add_argument(
        "--predictor",
        choices=PREDICTORS,
        default="secant",
        help="start of each step: the walk's last two points extrapolated (secant) or the last one (none)",
    )
    p.add_argument("--retries", type=int, default=2, help="step halvings before a point is reported failed")
    add_shared_options(p, "--set")
    p.add_argument(
        "--branches",
        type=_count("--branches", 1),
        help="continuation branches, each from its own start (default 1, or the number of workers)",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_count("--workers", 1),
        help="run the branches on a Dask LocalCluster of N processes",
    )
    where.add_argument("--scheduler", metavar="ADDRESS", help="run the branches on an existing Dask cluster")
    add_shared_options(p, "--no-plots")
    p.set_defaults(func=cmd_power_curve)


def cmd_power_curve(args: argparse.Namespace) -> int:
    prob = apply_sets(load_problem(args.target), args.set)
    if prob.ocp is None:
        raise LaksaError(f"problem '{prob.name}' has no [ocp] section ({prob.file})")
    if args.max_step is not None and not args.max_step > 0:
        raise LaksaError(f"--max-step: expected a positive step, got {args.max_step:g}")
    checks.integer("--retries", args.retries, 0, 10)
    out = check_output_folder(
        args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_power_curve")
    )
    winds = args.wind
    print(
        f"Power curve of {prob.name} (model {prob.model.name}): "
        f"{args.param} {', '.join(f'{w:g}' for w in winds)}"
    )

    def landed(pt) -> None:
        print(
            f"    {pt.wind:g} m/s: {pt.status}, {pt.iterations} iterations, {pt.cpu_s:.2f} s CPU, "
            f"steps from {'/'.join(pt.starts) or 'the cold start'}, "
            f"mean power {pt.mean_power:.6g} W, max tension {pt.max_tension:.5g} N"
            + (f"; fails its checks: {pt.checks}" if pt.checks else ""),
            flush=True,
        )

    options = dict(
        max_step=args.max_step,
        retries=args.retries,
        predictor=args.predictor,
        intervals=args.intervals,
        refine=args.refine,
        print_level=0,
    )
    branches = args.branches or args.workers or 1
    try:
        with progress_lines(PROGRESS_EVERY):
            if branches == 1 and args.scheduler is None:
                curve = power_curve(prob, winds, parameter=args.param, on_point=landed, **options)
                results = []
            else:
                curve, results = branched_power_curve(
                    args.target,
                    winds,
                    branches=branches,
                    sets=parse_sets(args.set),
                    parameter=args.param,
                    workers=args.workers,
                    scheduler=args.scheduler,
                    **options,
                )
    except (KeyError, ValueError) as exc:
        raise LaksaError(str(exc).strip("\"'")) from None
    _print_curve(curve, results)
    bound = "no tension bound" if curve.tension_limit is None else f"tension bound {curve.tension_limit:g} N"
    print(
        f"  cut-in (lowest wind with positive power): {_wind_or_none(curve.cut_in)}; "
        f"rated ({bound} active): {_wind_or_none(curve.rated)}"
    )
    for pt in curve.failed_checks:
        print(f"  WARNING: {pt.wind:g} m/s converged but fails its checks: {pt.checks}")
    # a converged point that fails its checks (under-resolved, compressive lines, ...) is
    # not a plain success: the folder is kept as failed and the exit code says so
    good = len(curve.converged) == len(curve.points) and not curve.failed_checks
    with StagedFolder(out) as staged:
        files = curve.write(staged.path, plots=not args.no_plots, final=out)
        plots = [f.name for f in files if f.suffix == ".png"]
        return finish(staged, good, "Power curve (power_curve.csv, power_curve.json, points/)", plots)


def _print_curve(curve, results) -> None:
    """The start(s), one line per point, and the branches."""
    s = curve.start
    print(
        f"  start at {s.wind:g} (the optimize path): {s.status}, {s.iterations} iterations, "
        f"{s.cpu_s:.2f} s CPU (NLP and solver build {s.build_s:.2f} s), mean power {s.mean_power:.6g} W"
    )
    r = curve.resolve
    if r is not None:
        print(
            f"  re-solved on the parametric NLP: {r.status}, {r.iterations} iterations, {r.cpu_s:.2f} s CPU, "
            f"mean power {r.mean_power:.6g} W"
        )
    for b in results:
        winds = f"{b.branch.winds[0]:g}..{b.branch.winds[-1]:g}"
        print(f"  branch {winds} from its start at {b.branch.anchor:g}: {b.cpu_s:.1f} s CPU on its worker")
    print(
        f"  {'wind':>6} {'power [W]':>11} {'period [s]':>10} {'T max [N]':>10} {'bound':>5} "
        f"{'iter':>5} {'CPU [s]':>8}  status"
    )
    for pt in curve.points:
        active = "yes" if tension_at_bound(pt, curve.tension_limit) else "-"
        print(
            f"  {pt.wind:6.2f} {pt.mean_power:11.5g} {pt.period:10.4g} {pt.max_tension:10.5g} {active:>5} "
            f"{pt.iterations:5d} {pt.cpu_s:8.2f}  {pt.status}"
        )


def _wind_or_none(wind: float | None) -> str:
    return "not among the points" if wind is None else f"{wind:g} m/s"
