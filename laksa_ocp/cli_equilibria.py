"""``laksa-ocp equilibria PROBLEM --grid KEY=START:STOP:N ...``: equilibria and their
stability over a parameter grid, serially or on Dask (``--workers N``: a LocalCluster;
``--scheduler ADDRESS``: an existing cluster), written as CSV
(:mod:`laksa_ocp.equilibrium_grid`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .cli_common import EXIT_OK, add_shared_options, parse_sets
from .cli_montecarlo import _count
from .equilibrium_grid import equilibrium_grid, grid_axis
from .output import check_output_file


def add_equilibria_parser(sub) -> None:
    """The ``equilibria`` subcommand."""
    p = sub.add_parser("equilibria", help="equilibria and their stability over a parameter grid (Dask)")
    p.add_argument("target", help="bundled problem (e.g. kite_surf/pull_up) or TOML path")
    p.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=START:STOP:N",
        help="a grid axis: N values from START to STOP, or KEY=V1,V2,... (SI); repeat for more axes",
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=_count("--workers", 1), help="start a Dask LocalCluster of N processes"
    )
    where.add_argument("--scheduler", metavar="ADDRESS", help="use an existing Dask cluster")
    add_shared_options(p, "--set")
    p.add_argument("--out", help="CSV file (default laksa_output/<problem>_equilibria.csv)")
    p.set_defaults(func=cmd_equilibria)


def cmd_equilibria(args: argparse.Namespace) -> int:
    """Solve the grid, print a summary line, write the CSV."""
    axes = dict(grid_axis(text) for text in args.grid)
    name = Path(args.target).stem if args.target.endswith(".toml") else args.target.replace("/", "_")
    out = check_output_file(args.out or Path("laksa_output") / f"{name}_equilibria.csv")
    sizes = " x ".join(str(len(v)) for v in axes.values())
    where = (
        f"{args.workers} workers (LocalCluster)"
        if args.workers
        else (f"the cluster at {args.scheduler}" if args.scheduler else "this process (serial)")
    )
    print(f"Equilibria of {args.target} over {', '.join(axes)} ({sizes} points) on {where}")
    grid = equilibrium_grid(
        args.target, axes, sets=parse_sets(args.set), workers=args.workers, scheduler=args.scheduler
    )
    done = [pt for pt in grid.points if pt.converged]
    stable = sum(pt.stable for pt in done)
    print(f"  {len(done)}/{len(grid.points)} converged, {stable} stable")
    print(f"wrote {grid.write(out)}")
    return EXIT_OK
