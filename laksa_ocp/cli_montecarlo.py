"""``laksa-ocp montecarlo FOLDER``: Monte-Carlo flights of a saved optimal law.

Flies the law of a solution folder (as ``laksa-ocp simulate PROBLEM --law FOLDER
--feedback lqr`` does) ``--runs`` times on plants with parameters drawn from
``--set-dist`` distributions, serially or on Dask (``--workers N``: a LocalCluster;
``--scheduler ADDRESS``: an existing cluster), and writes the runs and their summary
as CSV and JSON.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import checks
from .checks import ArgumentError
from .cli_common import EXIT_OK
from .mechanics.wind import WIND_TYPES
from .ocp.flight import FlightOptions
from .ocp.montecarlo import FlightKernel, MonteCarloSpec, load_law, parse_distribution, run_montecarlo
from .output import check_output_file


def add_montecarlo_parser(sub) -> None:
    """The ``montecarlo`` subcommand."""
    p = sub.add_parser("montecarlo", help="Monte-Carlo flights of a saved optimal law under uncertainty")
    p.add_argument("folder", help="solution folder written by `laksa-ocp optimize --out`")
    p.add_argument(
        "--runs", type=_count("--runs", 1), default=200, help="number of flights, >= 1 (default 200)"
    )
    p.add_argument(
        "--set-dist",
        action="append",
        default=[],
        metavar="NAME=normal:MEAN,STD|NAME=uniform:LOW,HIGH",
        help="plant parameter distribution, values in the parameter's SI unit (optionally ':UNIT' "
        "to state it), e.g. aero.Czalpha=normal:-3.0,0.2; a normal draw outside the "
        "parameter's range is drawn again",
    )
    p.add_argument(
        "--seed", type=_count("--seed", 0), default=0, help="base seed, >= 0 (run i: seeds [S, i])"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=_count("--workers", 1), help="start a Dask LocalCluster of N processes"
    )
    where.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    p.add_argument("--feedback", choices=("none", "lqr"), default="lqr", help="none: open loop; lqr: TV-LQR")
    p.add_argument(
        "--periods", type=_count("--periods", 1), default=2, help="periods flown per run (default 2)"
    )
    p.add_argument("--wind", choices=WIND_TYPES, help="plant wind model (default: the problem's)")
    p.add_argument(
        "--gust-phase",
        action="store_true",
        help="draw each run's gust phase in [0, 2 pi) (needs the shear_gust wind)",
    )
    p.add_argument(
        "--output", help="output averaged over each run (default: the law's mean_output objective)"
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="results FILE.csv (one row per run) and FILE.json (runs and summary); "
        "default laksa_output/<problem>_montecarlo",
    )
    p.set_defaults(func=cmd_montecarlo)


def _count(option: str, low: int):
    def convert(text: str) -> int:
        try:
            return checks.integer(option, int(text), low)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got '{text}'") from None

    return convert


def cmd_montecarlo(args: argparse.Namespace) -> int:
    """Fly the runs, print the summary, write CSV and JSON."""
    prob, law = load_law(args.folder, args.feedback)
    specs = {s.name: s for s in prob.parameters.specs}
    dists = tuple(parse_distribution(text, specs) for text in args.set_dist)
    spec = MonteCarloSpec(dists, args.runs, args.seed, args.gust_phase)
    stem = (
        Path(args.out) if args.out else Path("laksa_output") / (prob.name.replace("/", "_") + "_montecarlo")
    )
    stem = stem.with_suffix("") if stem.suffix in (".csv", ".json") else stem
    for suffix in (".csv", ".json"):
        check_output_file(stem.with_suffix(suffix))
    opts = FlightOptions(rtol=prob.sim_options.rtol, atol=prob.sim_options.atol)
    try:
        kernel = FlightKernel.build(
            law, periods=args.periods, wind=args.wind, options=opts, output=args.output
        )
    except ArgumentError as exc:
        raise exc.renamed("--output") from None
    if args.gust_phase and not kernel.gusty:
        raise ArgumentError("--gust-phase", "needs the shear_gust wind: add --wind shear_gust")
    where = (
        f"{args.workers} workers (LocalCluster)"
        if args.workers
        else (f"the cluster at {args.scheduler}" if args.scheduler else "this process (serial)")
    )
    print(
        f"Monte-Carlo flights of {args.folder} on {prob.name}: {spec.runs} runs of {args.periods} period(s), "
        f"feedback {args.feedback}, seed {spec.seed}, on {where}"
    )
    for d in dists:
        print(f"  {d.name} ~ {d.text()}")
    if spec.gust_phase:
        print("  gust phase ~ uniform:0,2pi rad")
    res = run_montecarlo(kernel, spec, workers=args.workers, scheduler=args.scheduler, progress=progress_line)
    print()
    print(res.summary_text())
    if res.payload:
        print(
            f"  flight kernel sent once per worker: {res.payload['pickle_bytes'] / 1e3:.0f} kB pickled, "
            f"{1e3 * res.payload['unpickle_s']:.1f} ms to load; cluster started in "
            f"{res.payload['cluster_start_s']:.1f} s"
        )
    for path in res.write(stem):
        print(f"wrote {path}")
    return EXIT_OK


def progress_line(done: int, total: int, crashed: int) -> None:
    """One line rewritten in place: runs done, crashed."""
    sys.stdout.write(f"\r  {done}/{total} runs flown, {crashed} crashed")
    sys.stdout.flush()
