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
from pathlib import Path

from .cli_common import add_shared_options, apply_sets, finish
from .exceptions import LaksaError
from .output import StagedFolder, check_output_file, check_output_folder
from .problems import load_problem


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
    add_shared_options(p, "--set")
    p.add_argument("--csv", help="also write the table to this CSV file")
    p.add_argument("--json", help="also write the branch to this JSON file")
    p.add_argument("--out", help="output folder (default laksa_output/<problem>_branch)")
    add_shared_options(p, "--no-plots")
    p.set_defaults(func=cmd_branch)


def cmd_branch(args: argparse.Namespace) -> int:
    prob = apply_sets(load_problem(args.target), args.set)
    key = start = stop = None
    if args.param:
        key, start, stop = parse_param(args.param)
    elif prob.branch_settings is None:
        raise LaksaError(f"problem '{prob.name}' has no [branch] section: give --param KEY=START:STOP")
    out = check_output_folder(args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_branch"))
    extra_csv = check_output_file(args.csv) if args.csv else None
    extra_json = check_output_file(args.json) if args.json else None
    try:
        branch = prob.branch(key, start, stop)
    except (KeyError, ValueError) as exc:
        raise LaksaError(str(exc).strip("\"'")) from None
    print(f"Problem {prob.name} (model {prob.model.name})")
    print(branch.summary())
    settings = prob.branch_settings
    same = settings is not None and settings.parameter == branch.parameter
    n_eig = settings.n_eigenvalues if same else min(4, prob.model.n_states)
    outputs = settings.outputs if same else None
    with StagedFolder(out) as staged:
        branch.to_csv(staged.path / "branch.csv", n_eig, outputs)
        branch.to_json(staged.path / "branch.json")
        plots = []
        if not args.no_plots:
            panels = list(settings.plots) if same and settings.plots else branch.default_panels()
            plots = [f.name for f in branch.save_plots(panels, staged.path)]
        # a branch is a good result when it covers the range (physically impossible
        # points are part of it, flagged in the table)
        good = branch.status in ("completed", "turned_back")
        code = finish(staged, good, "Branch (branch.csv: SI table; branch.json)", plots)
    if extra_csv is not None:
        print(f"  wrote {branch.to_csv(extra_csv, n_eig, outputs)}")
    if extra_json is not None:
        print(f"  wrote {branch.to_json(extra_json)}")
    return code
