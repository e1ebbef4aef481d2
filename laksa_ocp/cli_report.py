"""Command-line pieces for looking at runs: ``report.html`` and ``--animate``.

``simulate`` and ``optimize`` write ``report.html`` beside their results unless
``--no-report``; ``--animate`` also writes ``animation.mp4`` (with ``ffmpeg``) or
``animation.gif``. ``laksa-ocp report DIR`` does the same for a folder written earlier.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .checks import integer
from .exceptions import LaksaError


def add_report_arguments(p: argparse.ArgumentParser) -> None:
    """``--no-report`` and ``--animate`` of ``simulate`` and ``optimize``."""
    g = p.add_argument_group("looking at the run")
    g.add_argument("--no-report", action="store_true", help="do not write report.html")
    _add_animate(g)


def _frames(text: str) -> int:
    """argparse type of ``--frames`` (checked before any work): an integer >= 2."""
    try:
        return integer("value", int(text), 2)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 2, got '{text}'") from None


def _add_animate(g) -> None:
    g.add_argument(
        "--animate",
        action="store_true",
        help="also write the 3-D scene as animation.mp4 (needs ffmpeg) or animation.gif",
    )
    g.add_argument(
        "--frames", type=_frames, default=120, metavar="N", help="frames of the animation, >= 2 (default 120)"
    )


def write_run_outputs(
    args: argparse.Namespace,
    traj,
    summary: Mapping[str, Any],
    out: Path,
    panels: Sequence = (),
) -> list[tuple[str, str]]:
    """Write ``report.html`` (unless ``--no-report``) and, with ``--animate``, the
    animation of ``traj`` into ``out``; ``(label, file name in out)`` of each file written
    (printed by the caller once the folder has its final place)."""
    from .scene import scene_model

    if scene_model(traj) is None:
        if not getattr(args, "no_report", False) or getattr(args, "animate", False):
            print("  no 3-D drawing for this trajectory: report and animation skipped")
        return []
    written = []
    if not getattr(args, "no_report", False):
        from .report import write_report

        path = write_report(out / "report.html", traj, summary, panels=panels)
        written.append(("report", str(Path(path).relative_to(out))))
    if getattr(args, "animate", False):
        written.append(("animation", str(_animate(traj, out, args.frames).relative_to(out))))
    return written


def _animate(traj, out: Path, frames: int) -> Path:
    """Write the animation of ``traj`` into ``out``; its path."""
    from .animation import default_format, write_animation

    if frames < 2:
        raise LaksaError(f"--frames {frames}: give at least 2")
    fmt = default_format()
    if fmt == "gif":
        print("  (ffmpeg not found: the animation is a GIF)")
    return Path(write_animation(traj, out / "animation", max_frames=frames, fmt=fmt))


def cmd_report(args: argparse.Namespace) -> int:
    """``laksa-ocp report DIR``: ``report.html`` (and the animation) of a saved run."""
    from .report import report_folder
    from .results import Trajectory

    folder = Path(args.folder)
    if not folder.is_dir():
        raise LaksaError(f"{folder}: not a folder")
    target = Path(args.out) if args.out else folder / "report.html"
    path = report_folder(folder, target)
    print(f"wrote {path}")
    if args.animate:
        print(f"wrote {_animate(Trajectory.load(folder / 'trajectory.npz'), path.parent, args.frames)}")
    return 0


def add_report_parser(sub) -> None:
    """The ``report`` subcommand."""
    p = sub.add_parser("report", help="write report.html (interactive, self-contained) for a results folder")
    p.add_argument("folder", help="folder written by `laksa-ocp simulate` or `laksa-ocp optimize`")
    p.add_argument("--out", help="file to write (default FOLDER/report.html)")
    _add_animate(p)
    p.set_defaults(func=cmd_report)
