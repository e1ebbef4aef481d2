"""The ``branch`` command: an equilibrium branch of a problem by pseudo-arclength
continuation.

``laksa-ocp branch PROBLEM [--param KEY=START:STOP] [--csv FILE] [--json FILE] [--out DIR]``
continues the problem's equilibrium in ``KEY`` (a parameter such as
``environment.wind_speed``, a control such as ``power_ratio``; values in SI) or in the
problem's ``[branch]`` section when ``--param`` is not given, prints the bifurcations
and writes the table (``branch.csv``, ``branch.json``) and plots to ``DIR``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .exceptions import ConvergenceError, LaksaError


def parse_param(text: str) -> tuple[str, float, float]:
    """``"KEY=START:STOP"`` -> ``(KEY, START, STOP)``."""
    key, sep, rng = text.partition("=")
    lo, sep2, hi = rng.partition(":")
    if not sep or not sep2 or not key.strip():
        raise LaksaError(f"--param expects KEY=START:STOP (SI values), got '{text}'")
    try:
        return key.strip(), float(lo), float(hi)
    except ValueError:
        raise LaksaError(f"--param {key}: '{rng}' is not START:STOP with two numbers") from None


def add_branch_parser(sub) -> None:
    """The ``branch`` subcommand."""
    p = sub.add_parser(
        "branch", help="equilibrium branch: stability, folds and Hopf points along a parameter"
    )
    p.add_argument(
        "target", help="model name, bundled problem (e.g. kite_surf/branch_wind_speed) or TOML path"
    )
    p.add_argument(
        "--param",
        metavar="KEY=START:STOP",
        help="parameter or control and its range in SI, e.g. environment.wind_speed=3:15 "
        "(default: the problem's [branch] section)",
    )
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter (SI)"
    )
    p.add_argument("--csv", help="also write the table to this CSV file")
    p.add_argument("--json", help="also write the branch to this JSON file")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>_branch)")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=cmd_branch)


def cmd_branch(args: argparse.Namespace) -> int:
    from .cli import _apply_sets
    from .problems import load_problem

    prob = _apply_sets(load_problem(args.target), args.set)
    key = start = stop = None
    if args.param:
        key, start, stop = parse_param(args.param)
    elif prob.branch_settings is None:
        raise LaksaError(f"problem '{prob.name}' has no [branch] section: give --param KEY=START:STOP")
    try:
        branch = prob.branch(key, start, stop)
    except (KeyError, ValueError) as exc:
        raise LaksaError(str(exc).strip("\"'")) from None
    except ConvergenceError as exc:
        print(f"error: no branch: {exc}", file=sys.stderr)
        return 3
    print(f"Problem {prob.name} (model {prob.model.name})")
    print(branch.summary())
    settings = prob.branch_settings
    same = settings is not None and settings.parameter == branch.parameter
    n_eig = settings.n_eigenvalues if same else 4
    outputs = settings.outputs if same else None
    out = Path(args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_branch"))
    out.mkdir(parents=True, exist_ok=True)
    files = [branch.to_csv(out / "branch.csv", n_eig, outputs), branch.to_json(out / "branch.json")]
    if args.csv:
        files.append(branch.to_csv(args.csv, n_eig, outputs))
    if args.json:
        files.append(branch.to_json(args.json))
    if not args.no_plots:
        panels = list(settings.plots) if same and settings.plots else branch.default_panels()
        files += branch.save_plots(panels, out)
    for f in files:
        print(f"  wrote {f}")
    return 0 if branch.status in ("completed", "turned_back") else 3
