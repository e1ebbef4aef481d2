"""Plots of trajectories (matplotlib, no screen needed).

A panel is a list of signal names; a component of a vector signal is written
``"position_G[1]"``. Angles (unit ``rad``) are drawn in degrees, altitude positive up.
Besides signals against time (kind ``"time"``), a panel can draw a power against time
coloured by the reel-out and reel-in phases (``"phase_power"``) or the flight path in
the wind window, elevation against azimuth seen from the ground station
(``"wind_window"``).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import Trajectory  # noqa: E402

_COMPONENT = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")


#: what a panel draws: signals against time, a power coloured by reeling phase, or the
#: flight path in the wind window
PANEL_KINDS = ("time", "phase_power", "wind_window")
#: colours of the reel-out and reel-in phases
PHASE_COLOURS = {"reel-out": "tab:red", "reel-in": "tab:blue"}


@dataclass(frozen=True)
class Panel:
    """One figure panel.

    ``kind`` ``"time"``: ``signals`` against time; ``"phase_power"``: the one signal
    (a power) against time, coloured by the sign of ``reel_speed`` (reel-out where it is
    positive); ``"wind_window"``: the one signal (a position, Earth axes with ``x``
    upwind and ``z`` down) as elevation against azimuth, coloured likewise."""

    name: str
    signals: tuple[str, ...]
    title: str = ""
    kind: str = "time"

    def __post_init__(self) -> None:
        if self.kind not in PANEL_KINDS:
            raise ValueError(f"panel kind must be one of {PANEL_KINDS}, got {self.kind!r}")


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


def reel_out_mask(traj: Trajectory) -> np.ndarray | None:
    """True where the tether reels out (``reel_speed > 0``); None without a reel."""
    if "reel_speed" not in traj:
        return None
    return np.asarray(traj["reel_speed"]) > 0


def wind_window_angles(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth (from downwind, positive towards ``+y``) and elevation (above the
    horizon) of ``positions`` (Earth axes: ``x`` upwind, ``z`` down), in degrees."""
    r = np.asarray(positions, float)
    azimuth = np.degrees(np.arctan2(r[:, 1], -r[:, 0]))
    elevation = np.degrees(np.arctan2(-r[:, 2], np.hypot(r[:, 0], r[:, 1])))
    return azimuth, elevation


def _phase_runs(mask: np.ndarray) -> list[tuple[int, int, bool]]:
    """Contiguous runs ``(start, stop, reel_out)`` of ``mask``, each sharing its last
    sample with the next so the drawn line has no gaps."""
    edges = np.flatnonzero(np.diff(mask.astype(int))) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [len(mask)]])
    return [(int(a), int(min(b + 1, len(mask))), bool(mask[a])) for a, b in zip(starts, stops, strict=True)]


def _draw_by_phase(ax, x: np.ndarray, y: np.ndarray, mask: np.ndarray | None) -> None:
    """Draw ``y`` against ``x`` coloured by phase (one plain line when ``mask`` is None)."""
    if mask is None:
        ax.plot(x, y, color="tab:gray")
        return
    labelled = set()
    for a, b, out in _phase_runs(mask):
        phase = "reel-out" if out else "reel-in"
        label = phase if phase not in labelled else None
        labelled.add(phase)
        ax.plot(x[a:b], y[a:b], color=PHASE_COLOURS[phase], label=label)


def _plot_phase_power(traj: Trajectory, panel: Panel, ax) -> None:
    spec = panel.signals[0]
    y, unit = signal_series(traj, spec)
    t, mask = traj.t, reel_out_mask(traj)
    _draw_by_phase(ax, t, y, mask)
    if len(t) > 1 and t[-1] > t[0]:
        mean = float(np.trapezoid(y, t) / (t[-1] - t[0]))
        ax.axhline(mean, color="k", lw=0.8, ls="--", label=f"mean {mean:.4g} {unit}".rstrip())
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{spec} [{unit}]" if unit else spec)
    ax.legend(fontsize="small")


def _plot_wind_window(traj: Trajectory, panel: Panel, ax) -> None:
    azimuth, elevation = wind_window_angles(traj[panel.signals[0]])
    _draw_by_phase(ax, azimuth, elevation, reel_out_mask(traj))
    ax.plot(azimuth[:1], elevation[:1], "ko", ms=4, label="t = 0")
    ax.set_xlabel("azimuth from downwind [deg]")
    ax.set_ylabel("elevation [deg]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize="small")


def plot_panel(traj: Trajectory, panel: Panel, ax=None):
    """Draw one panel on ``ax`` (a new figure if ``None``); returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 3.6))
    if panel.kind != "time":
        draw = _plot_phase_power if panel.kind == "phase_power" else _plot_wind_window
        draw(traj, panel, ax)
        ax.set_title(panel.title or panel.name)
        ax.grid(True, alpha=0.3)
        return ax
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
    return save_panel_figures(panels, folder, lambda panel, ax: plot_panel(traj, panel, ax))


def save_panel_figures(
    panels: Sequence[Any], folder: str | Path, draw: Callable[[Any, Any], Any], height: float = 3.6
) -> list[Path]:
    """One PNG a panel, ``<folder>/<panel.name>.png`` (6.4 in wide, ``height`` in high),
    drawn by ``draw(panel, axes)``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for panel in panels:
        fig, ax = plt.subplots(figsize=(6.4, height))
        draw(panel, ax)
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
