"""The 3-D scene of a trajectory: each vehicle drawn as its shape at every sample.

A :class:`Scene` is built from a trajectory's named outputs only (attachment points, bar
ends, tether nodes, lumped masses and the ``wing_outline`` each model computes with its
other outputs): nothing is re-derived here. The same scene feeds the interactive report
(:mod:`laksa_ocp.report`) and the animations (:mod:`laksa_ocp.animation`).

Coordinates are Earth axes in metres (``x_E``, ``y_E``, ``z_E`` down, from the ground
anchor); :meth:`Scene.display` turns them into a right-handed frame with the altitude up
(``x``, ``-y``, ``-z``) for viewers.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .exceptions import LaksaError
from .mechanics.drawing import STATIONS
from .results import Trajectory

#: part kinds: an open polyline, a closed filled polygon, or separate markers
KINDS = ("line", "surface", "points")


@dataclass(frozen=True)
class Part:
    """One drawn element of the scene.

    Attributes
    ----------
    name
        Label shown in legends, e.g. ``"leading line A+"``.
    kind
        ``"line"``, ``"surface"`` (closed outline, filled) or ``"points"``.
    color
        CSS / matplotlib colour.
    points
        Earth-axis positions [m], shape ``(frames, n, 3)``.
    width
        Line width in pixels (marker radius for points).
    group
        Legend entry shared by similar parts (``"lines"``); the name when empty.
    """

    name: str
    kind: str
    color: str
    points: np.ndarray
    width: float = 1.5
    group: str = ""

    @property
    def legend(self) -> str:
        return self.group or self.name

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"part '{self.name}': kind must be one of {', '.join(KINDS)}")
        if self.points.ndim != 3 or self.points.shape[2] != 3:
            raise ValueError(f"part '{self.name}': points must have shape (frames, n, 3)")


@dataclass(frozen=True)
class Scene:
    """The drawing of a trajectory at a subset of its samples (the frames).

    Attributes
    ----------
    model
        Name of the model drawn.
    t
        Time of each frame [s], shape ``(frames,)``.
    parts
        The elements drawn at every frame.
    focus
        Point a close-up view follows (the vehicle, or the highest kite of several),
        Earth axes [m], shape ``(frames, 3)``.
    close_up
        Half-size [m] of a box around ``focus`` that holds the vehicle(s).
    path
        Trace of ``focus`` over the whole trajectory (all samples), shape ``(n, 3)``.
    """

    model: str
    t: np.ndarray
    parts: tuple[Part, ...]
    focus: np.ndarray
    close_up: float
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def n_frames(self) -> int:
        return len(self.t)

    @staticmethod
    def display(points: np.ndarray) -> np.ndarray:
        """Earth axes to the viewers' frame (``x``, ``-y``, altitude up)."""
        return np.asarray(points) * np.array([1.0, -1.0, -1.0])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners (Earth axes) of every point of every frame, the
        ground anchor included."""
        every = [p.points.reshape(-1, 3) for p in self.parts] + [np.zeros((1, 3)), self.path]
        allp = np.vstack(every)
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        return allp.min(axis=0), allp.max(axis=0)


def frame_indices(t: np.ndarray, max_frames: int) -> np.ndarray:
    """Sample indices nearest to ``max_frames`` times evenly spaced over ``t`` (unique,
    first and last included)."""
    t = np.asarray(t, dtype=float)
    if len(t) <= max_frames:
        return np.arange(len(t))
    want = np.linspace(t[0], t[-1], max_frames)
    idx = np.clip(np.searchsorted(t, want), 1, len(t) - 1)
    nearer_left = (want - t[idx - 1]) < (t[idx] - want)
    idx = np.where(nearer_left, idx - 1, idx)
    return np.unique(np.concatenate([[0], idx, [len(t) - 1]]))


# -- reading the named outputs --------------------------------------------------------
def _points(traj: Trajectory, name: str, idx: np.ndarray) -> np.ndarray:
    """Signal ``name`` (a stack of 3-vectors) at the frames, shape ``(frames, n, 3)``."""
    a = np.asarray(traj[name])[idx]
    return a.reshape(len(idx), -1, 3)


def _chain(traj: Trajectory, names: Sequence[str | None], idx: np.ndarray) -> np.ndarray:
    """Points named in order (``None``: the ground anchor), shape ``(frames, n, 3)``."""
    cols = [np.zeros((len(idx), 1, 3)) if n is None else _points(traj, n, idx) for n in names]
    return np.concatenate(cols, axis=1)


def _wing(traj: Trajectory, name: str, idx: np.ndarray, label: str = "wing") -> list[Part]:
    if name not in traj:
        return []
    return [Part(label, "surface", "#2c7fb8", _points(traj, name, idx), 1.5, "wing")]


def _size(outline: np.ndarray) -> float:
    """Largest extent of an outline (span) over its frames."""
    return float(np.nanmax(np.linalg.norm(outline[:, :, None] - outline[:, None, :], axis=-1)))


_LINE = "#444444"
_TRAILING = "#d95f02"
_BAR = "#111111"
_TETHER = "#555555"
_MASS = "#7570b3"


def _line(
    traj: Trajectory, idx: np.ndarray, label: str, ends: list[str | None], color: str, group: str
) -> Part:
    """A straight line between named points (``None``: the ground anchor)."""
    return Part(label, "line", color, _chain(traj, ends, idx), group=group)


def _kite_surf(traj: Trajectory, idx: np.ndarray) -> tuple[list[Part], str, float]:
    bar_ends = _chain(traj, ["position_C+", "position_C-"], idx)
    centre = bar_ends.mean(axis=1, keepdims=True)
    knot = _points(traj, "position_knot", idx)
    short = np.concatenate([knot, centre, np.zeros_like(centre)], axis=1)  # knot, bar centre, anchor
    parts = _wing(traj, "wing_outline", idx)
    parts += [
        _line(traj, idx, f"leading line A{s}", [f"position_A{s}", "position_knot"], _LINE, "lines")
        for s in "+-"
    ]
    parts.append(Part("short line", "line", _LINE, short, group="lines"))
    parts += [
        _line(
            traj,
            idx,
            f"trailing line B{s}",
            [f"position_B{s}", f"position_C{s}"],
            _TRAILING,
            "trailing lines",
        )
        for s in "+-"
    ]
    parts.append(Part("control bar", "line", _BAR, bar_ends, 4.0))
    return parts, "position_G", _close_up(parts)


def _kite_acrobat(traj: Trajectory, idx: np.ndarray) -> tuple[list[Part], str, float]:
    parts = _wing(traj, "wing_outline", idx)
    parts += [_line(traj, idx, f"line A{s}", [None, f"position_A{s}"], _LINE, "lines") for s in "+-"]
    return parts, "position_G", _close_up(parts)


def _kite_flex(traj: Trajectory, idx: np.ndarray) -> tuple[list[Part], str, float]:
    nodes = _points(traj, "node_positions", idx)
    parts = _wing(traj, "wing_outline", idx)
    parts += [
        Part("tether rods", "line", _TETHER, nodes, 2.0, "tether"),
        Part("rod joints", "points", _MASS, nodes[:, 1:-1], 2.5, "rod joints"),
    ]
    if "wing_outline" in traj:
        outline = _points(traj, "wing_outline", idx)
        knot = _points(traj, "position_knot", idx)
        # the three-line bridle: the knot to the leading edge at mid-span and at the quarters
        for k, where in (
            (STATIONS // 2, "centre"),
            (STATIONS // 4, "left"),
            (STATIONS - 1 - STATIONS // 4, "right"),
        ):
            parts.append(
                Part(
                    f"bridle {where}",
                    "line",
                    _LINE,
                    np.concatenate([knot, outline[:, k : k + 1]], axis=1),
                    1.0,
                    "bridle",
                )
            )
    return parts, "position_kite", _close_up(parts)


def _kite_elastic(traj: Trajectory, idx: np.ndarray) -> tuple[list[Part], str, float]:
    kites = sorted(
        (
            int(n[4 : -len("_position")])
            for n in traj.names
            if n.startswith("kite") and n.endswith("_position")
        ),
    )
    tethers = sorted(
        int(n[6 : -len("_nodes")]) for n in traj.names if n.startswith("tether") and n.endswith("_nodes")
    )
    parts: list[Part] = []
    for k in kites:
        parts += _wing(traj, f"kite{k}_wing_outline", idx, label=f"kite {k}")
    for j in tethers:
        nodes = _points(traj, f"tether{j}_nodes", idx)
        parts.append(Part(f"tether {j}", "line", _TETHER, nodes, 1.5, "tethers"))
        if nodes.shape[1] > 2:
            parts.append(Part(f"tether {j} masses", "points", _MASS, nodes[:, 1:-1], 2.5, "lumped masses"))
    # the close-up follows the highest kite at the start
    top = max(kites, key=lambda k: -float(traj[f"kite{k}_position"][0][2]))
    return parts, f"kite{top}_position", _close_up([p for p in parts if p.name == f"kite {top}"])


def _close_up(parts: list[Part]) -> float:
    """Half-size of a close-up box: three quarters of the span (5 m without a wing)."""
    wings = [p for p in parts if p.kind == "surface"]
    return 0.75 * _size(wings[0].points[:1]) if wings else 5.0


#: (model, signals that identify its trajectories, builder) in the order tried
SCENE_BUILDERS: list[tuple[str, tuple[str, ...], Callable]] = [
    ("kite_surf", ("position_C+", "position_C-", "position_A+", "position_B+", "position_knot"), _kite_surf),
    ("kite_acrobat", ("position_O2", "position_A+", "position_A-"), _kite_acrobat),
    ("kite_flex", ("node_positions", "position_knot", "position_kite"), _kite_flex),
    ("kite_elastic", ("kite1_position", "tether1_nodes"), _kite_elastic),
]


def scene_model(traj: Trajectory) -> str | None:
    """Name of the model whose drawing fits ``traj`` (``None`` if none does)."""
    for name, needed, _ in SCENE_BUILDERS:
        if all(n in traj for n in needed):
            return name
    return None


def build_scene(traj: Trajectory, max_frames: int = 400) -> Scene:
    """The scene of ``traj`` at up to ``max_frames`` evenly spaced times.

    Raises
    ------
    LaksaError
        If the trajectory has none of the signal sets a drawing needs (see
        :data:`SCENE_BUILDERS`).
    """
    if max_frames < 2:
        raise ValueError("max_frames must be at least 2")
    name = scene_model(traj)
    if name is None:
        wanted = "; ".join(f"{m}: {', '.join(n)}" for m, n, _ in SCENE_BUILDERS)
        raise LaksaError(
            f"no 3-D drawing for this trajectory: it lacks the signals of every model ({wanted})"
        )
    builder = next(b for m, _, b in SCENE_BUILDERS if m == name)
    idx = frame_indices(traj.t, max_frames)
    parts, focus_name, close_up = builder(traj, idx)
    focus_all = np.asarray(traj[focus_name])
    return Scene(
        model=name,
        t=np.asarray(traj.t)[idx],
        parts=tuple(parts),
        focus=focus_all[idx],
        close_up=float(close_up),
        path=focus_all,
    )
