"""3-D animations of a trajectory: the scene of :mod:`laksa_ocp.scene` as MP4 or GIF.

Two views side by side, the whole system and a close-up that follows the vehicle, drawn
with matplotlib (no screen needed). MP4 needs ``ffmpeg`` on the ``PATH``; without it the
animation is a GIF (Pillow, a matplotlib dependency).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Poly3DCollection  # noqa: E402

from .results import Trajectory  # noqa: E402
from .scene import Scene, build_scene  # noqa: E402

if TYPE_CHECKING:
    from typing_extensions import Unpack

#: formats :func:`write_animation` can write
FORMATS = ("mp4", "gif")


def ffmpeg_available() -> bool:
    """True if ``ffmpeg`` is on the ``PATH`` (MP4 output possible)."""
    return shutil.which("ffmpeg") is not None


def default_format() -> str:
    """``"mp4"`` when ``ffmpeg`` is available, else ``"gif"``."""
    return "mp4" if ffmpeg_available() else "gif"


def _cube(ax, centre: np.ndarray, half: float) -> None:
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))


def animate_scene(
    scene: Scene,
    path: str | Path,
    *,
    fps: int = 20,
    dpi: int = 90,
    fmt: str | None = None,
) -> Path:
    """Write ``scene`` as an animation, one frame per scene frame.

    Parameters
    ----------
    scene
        The scene (see :func:`laksa_ocp.scene.build_scene`).
    path
        Output file; its suffix is replaced by the format's.
    fps
        Frames per second of the file.
    dpi
        Resolution (the figure is 10 x 5 inches).
    fmt
        ``"mp4"`` or ``"gif"`` (default: :func:`default_format`).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ValueError
        For an unknown format, or ``"mp4"`` without ``ffmpeg``.
    """
    fmt = fmt or default_format()
    if fmt not in FORMATS:
        raise ValueError(f"animation format '{fmt}' unknown; choose one of {', '.join(FORMATS)}")
    if fmt == "mp4" and not ffmpeg_available():
        raise ValueError("MP4 needs ffmpeg on the PATH; write a GIF instead (fmt='gif')")
    path = Path(path).with_suffix("." + fmt)
    fig = plt.figure(figsize=(10, 5))
    views = [fig.add_subplot(1, 2, k + 1, projection="3d") for k in range(2)]
    lo, hi = (Scene.display(b) for b in scene.bounds())
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)
    whole_centre, whole_half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * 1.05
    focus = Scene.display(scene.focus)
    path_xyz = Scene.display(scene.path)
    artists = []
    for k, ax in enumerate(views):
        ax.set_title("whole system" if k == 0 else "close-up", fontsize=10)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.set_ylabel("-y [m]", fontsize=8)
        ax.set_zlabel("altitude [m]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.view_init(elev=20, azim=-125)
        ax.plot(*path_xyz.T, color="#2c7fb8", alpha=0.3, lw=0.8)
        ax.scatter([0], [0], [0], color="#333333", s=8)
        mine = []
        for part in scene.parts:
            pts = Scene.display(part.points[0])
            if part.kind == "surface":
                poly = Poly3DCollection([pts], facecolor=part.color, edgecolor=part.color, alpha=0.5)
                ax.add_collection3d(poly)
                mine.append(poly)
            elif part.kind == "points":
                (line,) = ax.plot(*pts.T, ls="", marker="o", ms=part.width, color=part.color)
                mine.append(line)
            else:
                (line,) = ax.plot(*pts.T, color=part.color, lw=0.6 * part.width)
                mine.append(line)
        artists.append(mine)
    _cube(views[0], whole_centre, whole_half)
    label = fig.text(0.5, 0.02, "", ha="center", fontsize=10)

    def update(i: int):
        for mine in artists:
            for part, art in zip(scene.parts, mine, strict=True):
                pts = Scene.display(part.points[i])
                if part.kind == "surface":
                    art.set_verts([pts])
                else:
                    art.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
        _cube(views[1], focus[i], scene.close_up)
        label.set_text(f"{scene.model}   t = {scene.t[i]:.2f} s")
        return [a for mine in artists for a in mine] + [label]

    anim = FuncAnimation(fig, update, frames=scene.n_frames, blit=False)
    writer = (
        FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
        if fmt == "mp4"
        else PillowWriter(fps=fps)
    )
    try:
        anim.save(path, writer=writer, dpi=dpi)
    finally:
        plt.close(fig)
    return path


class AnimationKeywords(TypedDict, total=False):
    """The file settings of :func:`animate_scene` (``fps``, ``dpi``, ``fmt``) that
    :func:`write_animation` passes on."""

    fps: int
    dpi: int
    fmt: str | None


def write_animation(
    traj: Trajectory, path: str | Path, *, max_frames: int = 200, **keywords: Unpack[AnimationKeywords]
) -> Path:
    """Build the scene of ``traj`` (up to ``max_frames`` frames evenly spaced in time)
    and write it with :func:`animate_scene` (the keywords of :class:`AnimationKeywords`);
    returns the file written."""
    return animate_scene(build_scene(traj, max_frames), path, **keywords)
