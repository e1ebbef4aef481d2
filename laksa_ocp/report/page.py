"""``report.html``: one self-contained page per run.

The page holds its data (the scene of :mod:`laksa_ocp.scene`, the named time series and
the run's summary) as JSON with base64 float32 arrays, and the viewer's script and style
inline: it opens from disk with no network access and needs no plotting library (a
report is a few hundred kB where a page carrying a general plotting library would start
at several MB).
"""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import LaksaError
from ..plotting import Panel, default_panels
from ..results import Trajectory
from ..scene import Scene, build_scene

_HERE = Path(__file__).parent

#: most samples of each time series kept in the page (evenly spaced in time)
MAX_SERIES_SAMPLES = 1500
#: most time series kept (scalars first, then components of small vectors)
MAX_SERIES = 400
#: vectors up to this size are split into components ``name[i]``
MAX_COMPONENTS = 4


def _b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def _series(
    traj: Trajectory, max_samples: int, first: Sequence[str] = ()
) -> tuple[np.ndarray, list[dict[str, str]]]:
    """Time grid and the drawable series (angles in degrees), subsampled: the signals
    named in ``first`` (``"name"`` or ``"name[i]"``), then the scalar outputs and
    controls, the scalar states, and the components of small vectors, up to
    :data:`MAX_SERIES` in all."""
    from ..scene import frame_indices

    idx = frame_indices(traj.t, max_samples)
    out = []
    states = set(traj.state_names)
    wanted = [n.split("[", 1)[0] for n in first if n.split("[", 1)[0] in traj]
    scalars = [n for n in traj.names if np.ndim(traj[n]) == 1]
    vectors = [n for n in traj.names if np.ndim(traj[n]) == 2 and traj[n].shape[1] <= MAX_COMPONENTS]
    ordered = wanted + [n for n in scalars if n not in states] + [n for n in scalars if n in states] + vectors
    for name in dict.fromkeys(ordered):
        values = np.asarray(traj[name], dtype=float)[idx]
        unit = traj.units.get(name, "")
        if unit in ("rad", "rad/s"):
            values, unit = np.degrees(values), unit.replace("rad", "deg")
        columns = (
            [(name, values)]
            if values.ndim == 1
            else [(f"{name}[{j}]", values[:, j]) for j in range(values.shape[1])]
        )
        for label, col in columns:
            if len(out) >= MAX_SERIES:
                break
            out.append({"name": label, "unit": unit or "-", "data": _b64(col)})
    return np.asarray(traj.t)[idx], out


def summary_rows(summary: Mapping[str, Any]) -> list[tuple[str, str]]:
    """Label/value rows of a run summary (``summary.json`` of ``simulate`` or
    ``optimize``): status first, then the figures a reader looks for."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool) or v is None:
            return str(v)
        if isinstance(v, float):
            return "nan" if math.isnan(v) else f"{v:.6g}"
        if isinstance(v, (list, tuple)):
            return ", ".join(fmt(x) for x in v)
        return str(v)

    labels = [
        ("problem", "problem"),
        ("status", "status"),
        ("success", "converged"),
        ("message", "message"),
        ("objective", "objective"),
        ("terms", "objective terms"),
        ("period_s", "period [s]"),
        ("t_end_s", "end time [s]"),
        ("samples", "samples"),
        ("resimulation_error", "re-simulation mismatch"),
        ("interval_error", "interval mismatch"),
        ("wall_time_s", "wall time [s]"),
        ("real_time_factor", "real-time factor"),
    ]
    rows = [(label, fmt(summary[k])) for k, label in labels if k in summary]
    stats = summary.get("stats") or {}
    for k, label in (
        ("iterations", "IPOPT iterations"),
        ("variables", "NLP variables"),
        ("constraints", "NLP constraints"),
        ("build_s", "build time [s]"),
        ("solve_s", "solve time [s]"),
    ):
        if k in stats:
            rows.append((label, fmt(stats[k])))
    violations = summary.get("violations") or []
    if violations:  # worst first
        name, value = violations[0]
        rows.append((f"worst violation: {name}", fmt(value)))
    return rows


def summary_warnings(summary: Mapping[str, Any], traj: Trajectory) -> list[str]:
    """What a reader should not miss: a failed solve, an integration that stopped early,
    warnings recorded in the summary."""
    out = [str(w) for w in summary.get("warnings", [])]
    if summary.get("success") is False:
        out.append(f"the optimal-control solve did not converge: {summary.get('status', 'unknown status')}")
    if traj.status != "completed":
        out.append(f"integration stopped early ({traj.status}): {traj.message}")
    return out


def report_data(
    traj: Trajectory,
    summary: Mapping[str, Any] | None = None,
    *,
    title: str = "",
    panels: Sequence[Panel] = (),
    max_frames: int = 400,
    scene: Scene | None = None,
) -> dict[str, Any]:
    """Everything the page shows, as JSON-ready data."""
    summary = dict(summary or {})
    scene = scene or build_scene(traj, max_frames)
    legend: dict[str, tuple[str, str]] = {}
    parts = []
    for p in scene.parts:
        pts = Scene.display(p.points)
        parts.append(
            {
                "name": p.name,
                "kind": p.kind,
                "color": p.color,
                "width": p.width,
                "n": int(pts.shape[1]),
                "data": _b64(pts),
            }
        )
        legend.setdefault(p.legend, (p.color, p.kind))
    chosen = list(panels) or default_panels(traj)
    t, series = _series(traj, MAX_SERIES_SAMPLES, [s for pn in chosen for s in pn.signals])
    names = {s["name"] for s in series}
    panel_data = [
        {"title": pn.title or pn.name, "signals": [s for s in pn.signals if s in names]} for pn in chosen
    ]
    return {
        "title": title or str(summary.get("problem") or traj.meta.get("problem") or "laksa-ocp run"),
        "model": scene.model,
        "summary": summary_rows(summary) or [("status", traj.status)],
        "warnings": summary_warnings(summary, traj),
        "ok": traj.status == "completed" and summary.get("success", True) is not False,
        "scene": {
            "t": _b64(scene.t),
            "parts": parts,
            "focus": _b64(Scene.display(scene.focus)),
            "path": _b64(Scene.display(scene.path)),
            "close_up": scene.close_up,
        },
        "legend": [[color, label] for label, (color, _) in legend.items()],
        "series": {"t": _b64(t), "signals": series, "panels": [p for p in panel_data if p["signals"]]},
    }


def render_page(data: Mapping[str, Any]) -> str:
    """The HTML text of a report from :func:`report_data`."""
    template = (_HERE / "template.html").read_text(encoding="utf-8")
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    status = "ok" if data["ok"] else "bad"
    return (
        template.replace("{{title}}", html.escape(data["title"]))
        .replace("{{model}}", html.escape(data["model"]))
        .replace("{{status_class}}", "" if status == "ok" else "bad")
        .replace("{{status_text}}", "completed" if status == "ok" else "check the warnings")
        .replace("{{style}}", (_HERE / "viewer.css").read_text(encoding="utf-8"))
        .replace("{{script}}", (_HERE / "viewer.js").read_text(encoding="utf-8"))
        .replace("{{data}}", payload)
    )


def write_report(
    path: str | Path,
    traj: Trajectory,
    summary: Mapping[str, Any] | None = None,
    *,
    title: str = "",
    panels: Sequence[Panel] = (),
    max_frames: int = 400,
) -> Path:
    """Write the interactive report of ``traj`` to ``path`` (``report.html``).

    Parameters
    ----------
    path
        File to write.
    traj
        The run's trajectory (SI signals, with the model's drawing outputs).
    summary
        The run's summary (the dict written to ``summary.json``).
    title
        Page title (default: the problem name).
    panels
        Time-series panels shown first (default: the trajectory's default panels).
    max_frames
        Most frames of the 3-D scene (evenly spaced in time).

    Returns
    -------
    Path
        The file written.
    """
    data = report_data(traj, summary, title=title, panels=panels, max_frames=max_frames)
    path = Path(path)
    path.write_text(render_page(_finite(data)), encoding="utf-8")
    return path


def _finite(obj: Any) -> Any:
    """``obj`` with non-finite floats replaced by ``None`` (strict JSON)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def report_folder(folder: str | Path, out: str | Path | None = None, *, max_frames: int = 400) -> Path:
    """Write ``report.html`` for a folder written by ``simulate`` or ``optimize``
    (``trajectory.npz`` and, if present, ``summary.json``).

    Raises
    ------
    LaksaError
        If the folder has no ``trajectory.npz`` or its ``summary.json`` is not JSON.
    """
    folder = Path(folder)
    traj_file = folder / "trajectory.npz"
    if not traj_file.exists():
        raise LaksaError(f"{traj_file}: missing (not a folder written by simulate or optimize?)")
    summary: dict[str, Any] = {}
    summary_file = folder / "summary.json"
    if summary_file.exists():
        try:
            summary = json.loads(summary_file.read_text())
        except json.JSONDecodeError as exc:
            raise LaksaError(f"{summary_file}: not valid JSON ({exc})") from None
    traj = Trajectory.load(traj_file)
    return write_report(Path(out) if out else folder / "report.html", traj, summary, max_frames=max_frames)
