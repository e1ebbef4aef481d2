"""Pieces shared by the command-line subcommands: exit codes, ``--set`` overrides,
warnings, plots and the commit of a staged result folder."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from . import checks
from .cli_report import write_run_outputs
from .output import StagedFolder, write_json
from .plotting import default_panels, save_panels
from .problems import Problem
from .results import Trajectory

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


def arg_type(check, *args):
    """An argparse ``type`` running ``check(name, value, *args)`` on the parsed number."""

    def convert(text: str):
        try:
            value = float(text) if check is not checks.integer else int(text)
        except ValueError:
            kind = "an integer" if check is checks.integer else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind}, got '{text}'") from None
        try:
            return check("value", value, *args)
        except checks.ArgumentError as exc:
            raise argparse.ArgumentTypeError(str(exc).split(": ", 1)[1]) from None

    convert.__name__ = "number"
    return convert


#: options that several subcommands take, declared once: flag -> ``add_argument`` keywords
SHARED_OPTIONS: dict[str, dict[str, Any]] = {
    "--set": {
        "action": "append",
        "default": [],
        "metavar": "KEY=VALUE",
        "help": "change a fixed parameter (value in its SI unit; repeatable)",
    },
    "--no-plots": {"action": "store_true", "help": "write no plots"},
    "--intervals": {
        "type": arg_type(checks.integer, 1, checks.MAX_INTERVALS),
        "help": f"collocation intervals, 1..{checks.MAX_INTERVALS} (overrides the problem)",
    },
    "--degree": {
        "type": arg_type(checks.integer, 1, checks.MAX_DEGREE),
        "help": f"collocation degree, 1..{checks.MAX_DEGREE} (overrides the problem)",
    },
    "--refine": {
        "type": arg_type(checks.integer, 0, checks.MAX_REFINE_PASSES),
        "help": f"mesh refinement passes, 0..{checks.MAX_REFINE_PASSES} (overrides [ocp.refinement] passes)",
    },
}


def add_shared_options(parser: argparse.ArgumentParser, *flags: str, **helps: str) -> None:
    """Add the :data:`SHARED_OPTIONS` ``flags`` to ``parser``; ``helps`` replaces the help
    text of some (keyword: the flag without its dashes, ``-`` as ``_``)."""
    for flag in flags:
        keywords = {k: list(v) if isinstance(v, list) else v for k, v in SHARED_OPTIONS[flag].items()}
        keywords["help"] = helps.pop(flag.lstrip("-").replace("-", "_"), keywords["help"])
        parser.add_argument(flag, **keywords)
    if helps:
        raise ValueError(f"help text for options not added: {', '.join(helps)}")


def apply_sets(prob: Problem, sets: list[str]) -> Problem:
    """Apply ``--set table.key=value`` overrides (value in the schema's SI unit)."""
    if not sets:
        return prob
    changes = parse_sets(sets)
    prob.parameters = prob.parameters.replace(changes, source=f"{prob.parameters.source} with --set")
    return prob


def parse_sets(sets: list[str]) -> dict[str, float]:
    """``--set table.key=value`` overrides by name (values SI, finite)."""
    changes = {}
    for item in sets:
        if "=" not in item:
            raise checks.ArgumentError("--set", f"expected key=value, got '{item}'")
        k, v = item.split("=", 1)
        try:
            value = float(v)
        except ValueError:
            raise checks.ArgumentError(f"--set {k.strip()}", f"'{v}' is not a number") from None
        if not math.isfinite(value):
            raise checks.ArgumentError(f"--set {k.strip()}", f"expected a finite number, got {v}")
        changes[k.strip()] = value
    return changes


def print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(f"WARNING: {w}")


def plots(panels, traj, staged: StagedFolder) -> list[str]:
    """Draw the plots into the staged folder; their file names."""
    return [p.name for p in save_panels(traj, list(panels) or default_panels(traj), staged.path)]


def trajectory_summary(traj: Trajectory, wall: float) -> dict[str, Any]:
    """The ``summary.json`` entries of a flown trajectory that took ``wall`` seconds."""
    return {
        "status": traj.status,
        "message": traj.message,
        "warnings": traj.warnings,
        "t_end_s": float(traj.t[-1]),
        "tau_end": float(traj.tau[-1]),
        "samples": len(traj),
        "wall_time_s": wall,
        "real_time_factor": float(traj.t[-1] - traj.t[0]) / wall,
        "final_state": dict(zip(traj.state_names, traj.y[-1].tolist(), strict=True)),
    }


def write_trajectory_run(
    args: argparse.Namespace, prob: Problem, traj: Trajectory, summary: dict[str, Any], staged: StagedFolder
) -> int:
    """Write a flown trajectory, its summary, plots and report outputs into the staged
    folder and commit it (a good result when the flight completed and is plausible)."""
    traj.save(staged.path / "trajectory.npz")
    write_json(staged.path / "summary.json", summary)
    drawn = [] if args.no_plots else plots(prob.plots, traj, staged)
    files = write_run_outputs(args, traj, summary, staged.path, prob.plots)
    what = "Results (trajectory.npz: SI signals, named; summary.json)"
    return finish(staged, traj.completed and traj.plausible, what, drawn, files)


def finish(
    staged: StagedFolder,
    good: bool,
    what: str,
    plots: Sequence[str] = (),
    files: Sequence[tuple[str, str]] = (),
) -> int:
    """Commit a staged result folder and say where it went (with the plots and the other
    ``(label, name)`` files in it, at their final place); the exit code."""
    dest = staged.commit(good)
    for label, name in files:
        print(f"  {label} {dest / name}")
    for name in plots:
        print(f"  plot {dest / name}")
    if good:
        print(f"{what} written to {dest}")
        return EXIT_OK
    print(f"{what} kept in {dest} (not a good result: {staged.target} left as it was)")
    return EXIT_FAILED


def write_json_result(path: Path, data: dict, good: bool) -> None:
    """Write a ``--json`` result; one that is not good goes beside the file, as
    ``<name>.failed.json``, and leaves a previous good one as it was."""
    if not good:
        path = path.with_name(f"{path.stem}.failed{path.suffix or '.json'}")
    write_json(path, data)
    print(f"wrote {path}")
