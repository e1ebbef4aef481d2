"""Plots of trajectories (matplotlib, no screen needed).

A panel is a list of signal names; a component of a vector signal is written
``"position_G[1]"``. Angles (unit ``rad``) are drawn in degrees, altitude positive up.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import Trajectory  # noqa: E402

_COMPONENT = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")


@dataclass(frozen=True)
class Panel:
    """One figure panel: signals drawn against time."""

    name: str
    signals: tuple[str, ...]
    title: str = ""


def signal_series(traj: Trajectory, spec: str) -> tuple[np.ndarray, str]:
    """Values of ``spec`` (``"name"`` or ``"name[i]"``) for plotting, and their unit.

    Angles are converted to degrees.
    """
    m = _COMPONENT.match(spec)
    name = m.group("name") if m else spec
    values = traj[name]
    if m:
        values = values[:, int(m.group("index"))]
    elif values.ndim > 1:
        raise ValueError(f"signal '{name}' is a vector; give a component, e.g. '{name}[0]'")
    unit = traj.units.get(name, "")
    if unit == "rad":
        return np.degrees(values), "deg"
    if unit == "rad/s":
        return np.degrees(values), "deg/s"
    return values, unit


def unknown_signal(spec: str, sizes: dict[str, int]) -> str | None:
    """Why ``spec`` (``"name"`` or ``"name[i]"``) names no plottable series among
    ``sizes`` (signal name -> number of components), or ``None`` if it does."""
    m = _COMPONENT.match(spec)
    name = m.group("name") if m else spec
    if name not in sizes:
        return f"no signal '{name}'"
    if m and not int(m.group("index")) < sizes[name]:
        return (
            f"'{name}' has {sizes[name]} component(s): index {m.group('index')} outside 0..{sizes[name] - 1}"
        )
    if not m and sizes[name] > 1:
        return f"'{name}' is a vector; give a component, e.g. '{name}[0]'"
    return None


def plot_panel(traj: Trajectory, panel: Panel, ax=None):
    """Draw one panel on ``ax`` (a new figure if ``None``); returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6))
    units = set()
    for spec in panel.signals:
        y, unit = signal_series(traj, spec)
        units.add(unit)
        ax.plot(traj.t, y, label=spec)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(" / ".join(sorted(u for u in units if u)) or "-")
    ax.set_title(panel.title or panel.name)
    ax.grid(True, alpha=0.3)
    if len(panel.signals) > 1:
        ax.legend(fontsize="small")
    return ax


def save_panels(traj: Trajectory, panels: Sequence[Panel], folder: str | Path) -> list[Path]:
    """Write each panel to ``<folder>/<panel.name>.png``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for panel in panels:
        fig, ax = plt.subplots(figsize=(6.4, 3.6))
        plot_panel(traj, panel, ax)
        fig.tight_layout()
        path = folder / f"{panel.name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def default_panels(traj: Trajectory) -> list[Panel]:
    """A generic set: attitude, aerodynamic angles, altitude and every tension."""
    panels = []
    if "altitude" in traj:
        panels.append(Panel("altitude", ("altitude",), "Altitude of G"))
    if "alpha" in traj:
        panels.append(Panel("flow_angles", ("alpha", "beta"), "Angle of attack and sideslip"))
    if "euler_angles" in traj:
        panels.append(
            Panel("euler_angles", ("euler_angles[0]", "euler_angles[1]", "euler_angles[2]"), "Euler angles")
        )
    tensions = tuple(n for n in traj.names if n.startswith("tension") and traj[n].ndim == 1)
    if tensions:
        panels.append(Panel("tensions", tensions, "Line tensions"))
    return panels


def write_plots(panels: Sequence[Panel], traj: Trajectory, out: str | Path) -> list[Path]:
    """Save ``panels`` (the trajectory's default panels when empty) to ``out``, printing
    each file written; returns the files."""
    files = save_panels(traj, list(panels) or default_panels(traj), out)
    for f in files:
        print(f"  plot {f}")
    return files
