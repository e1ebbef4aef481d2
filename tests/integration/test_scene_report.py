"""The 3-D scene of every model, report.html and the animations.

The scene is checked against the model's own outputs (no geometry is re-derived in the
drawing): the wing outline spans the kite's span and carries the attitude of
``rotation_BE``, the lines join the named attachment points, KiteElastic's tethers run
through its lumped-mass states.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.animation import animate_scene, ffmpeg_available
from laksa_ocp.cli import main
from laksa_ocp.mechanics.drawing import OUTLINE_POINTS, STATIONS
from laksa_ocp.report import report_folder, summary_rows, summary_warnings, write_report
from laksa_ocp.scene import build_scene, frame_indices, scene_model

#: a short run of a bundled problem of every model (tau end)
RUNS = {
    "kite_surf": ("kite_surf/pull_up", 3.0),
    "kite_acrobat": ("kite_acrobat/example", 1.0),
    "kite_flex": ("kite_flex/steering", 0.5),
    "kite_elastic": ("kite_elastic/train_2", 1.0),
}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for model, (name, end) in RUNS.items():
        prob = lk.load_problem(name)
        out[model] = (prob, prob.simulate(end=end))
    return out


def _span(outline: np.ndarray) -> float:
    """Distance between the two wing tips (first and last leading-edge stations)."""
    return float(np.linalg.norm(outline[0] - outline[STATIONS - 1]))


def _part(scene, name):
    return next(p for p in scene.parts if p.name == name)


@pytest.mark.parametrize("model", list(RUNS))
def test_scene_of_every_model(runs, model):
    prob, traj = runs[model]
    assert scene_model(traj) == model
    scene = build_scene(traj, max_frames=7)
    assert scene.model == model and 2 <= scene.n_frames <= 9
    assert np.isclose(scene.t[0], traj.t[0]) and np.isclose(scene.t[-1], traj.t[-1])
    wings = [p for p in scene.parts if p.kind == "surface"]
    assert wings and all(w.points.shape[1] == OUTLINE_POINTS for w in wings)
    span_key = "kite_1.span" if model == "kite_elastic" else "kite.span"
    # tips at the same x_B and z_B: their distance is the span whatever the attitude (1e-9:
    # rounding of the rotation)
    for w in wings[:1]:
        for f in range(scene.n_frames):
            assert _span(w.points[f]) == pytest.approx(prob.parameters[span_key], rel=1e-9)
    for p in scene.parts:
        assert np.all(np.isfinite(p.points)), p.name
    assert scene.close_up > 0 and scene.focus.shape == (scene.n_frames, 3)


@pytest.mark.parametrize("model", ["kite_surf", "kite_acrobat"])
def test_wing_outline_carries_the_attitude(runs, model):
    _, traj = runs[model]
    idx = frame_indices(traj.t, 5)
    outline = traj["wing_outline"][idx].reshape(len(idx), -1, 3)
    R = traj["rotation_BE"][idx].reshape(len(idx), 3, 3)  # row-major body <- Earth
    G = traj["position_G"][idx]
    body = np.einsum("fij,fnj->fni", R, outline - G[:, None, :])
    # in body axes the outline is the same at every frame, symmetric in y_B (1e-9 m:
    # rounding of the rotation over a few metres)
    assert np.allclose(body, body[0], atol=1e-9)
    leading = body[0, :STATIONS]
    assert np.allclose(leading[:, 1], -leading[::-1, 1], atol=1e-9)
    assert np.all(body[0, :STATIONS, 0] > body[0, STATIONS:, 0][::-1])  # leading edge ahead


def test_kite_surf_lines_join_the_named_points(runs):
    _, traj = runs["kite_surf"]
    scene = build_scene(traj, max_frames=5)
    idx = frame_indices(traj.t, 5)
    bar = _part(scene, "control bar").points
    assert np.allclose(bar[:, 0], traj["position_C+"][idx]) and np.allclose(
        bar[:, 1], traj["position_C-"][idx]
    )
    lead = _part(scene, "leading line A+").points
    assert np.allclose(lead[:, 0], traj["position_A+"][idx]) and np.allclose(
        lead[:, 1], traj["position_knot"][idx]
    )
    short = _part(scene, "short line").points
    assert np.allclose(short[:, -1], 0.0)  # ends at the ground anchor
    trailing = _part(scene, "trailing line B-").points
    assert np.allclose(trailing[:, 1], traj["position_C-"][idx])


def test_kite_flex_tether_and_bridle(runs):
    prob, traj = runs["kite_flex"]
    scene = build_scene(traj, max_frames=5)
    idx = frame_indices(traj.t, 5)
    rods = _part(scene, "tether rods").points
    assert rods.shape[1] == prob.model.options["n_rods"] + 1
    assert np.allclose(rods[:, 0], 0.0)
    assert np.allclose(rods[:, -1], traj["position_knot"][idx])
    for where in ("centre", "left", "right"):
        assert np.allclose(_part(scene, f"bridle {where}").points[:, 0], traj["position_knot"][idx])


def test_kite_elastic_tethers_run_through_the_masses(runs):
    _, traj = runs["kite_elastic"]
    scene = build_scene(traj, max_frames=4)
    idx = frame_indices(traj.t, 4)
    tether = _part(scene, "tether 1").points
    masses = [
        np.stack([traj[f"tether1_mass{m}_{c}"][idx] for c in "xyz"], axis=1)
        for m in range(1, tether.shape[1] - 1)
    ]
    for m, pos in enumerate(masses, start=1):
        assert np.allclose(tether[:, m], pos, atol=1e-9 * np.max(np.abs(pos)))
    assert np.allclose(tether[:, 0], 0.0)  # tether 1 starts at the ground
    assert _part(scene, "tether 1 masses").points.shape[1] == len(masses)
    # the close-up follows the highest kite
    kites = [n for n in traj.names if re.fullmatch(r"kite\d+_position", n)]
    top = max(kites, key=lambda n: -traj[n][0][2])
    assert top == kites[-1]  # in a train the last kite flies highest
    assert np.allclose(scene.focus, traj[top][idx])


def test_frame_indices():
    t = np.r_[0.0, 0.1, 0.15, 0.5, 0.9, 1.0]
    assert list(frame_indices(t, 10)) == list(range(6))
    idx = frame_indices(np.linspace(0, 10, 1001), 11)
    assert idx[0] == 0 and idx[-1] == 1000 and np.all(np.diff(idx) > 0) and len(idx) == 11


def test_no_drawing_for_a_foreign_trajectory():
    traj = lk.Trajectory(np.arange(3.0), np.zeros((3, 1)), ["x"], 1.0, {"x": np.zeros(3)}, {"x": "m"})
    assert scene_model(traj) is None
    with pytest.raises(lk.LaksaError, match="no 3-D drawing"):
        build_scene(traj)


def _page_data(path):
    text = path.read_text()
    m = re.search(r'<script id="report-data" type="application/json">(.*?)</script>', text, re.S)
    return text, json.loads(m.group(1))


def test_report_is_self_contained_and_holds_the_run(runs, tmp_path):
    prob, traj = runs["kite_surf"]
    summary = {"problem": prob.name, "status": "completed", "objective": 12.5, "period_s": 3.2}
    path = write_report(tmp_path / "report.html", traj, summary, panels=prob.plots, max_frames=50)
    text, data = _page_data(path)
    # nothing to fetch: no external script, style, image or font
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert "@import" not in text and "url(" not in text
    assert data["model"] == "kite_surf"
    frames = np.frombuffer(base64.b64decode(data["scene"]["t"]), "<f4")
    assert 2 <= len(frames) <= 52 and np.isclose(frames[-1], traj.t[-1], rtol=1e-6)
    wing = next(p for p in data["scene"]["parts"] if p["kind"] == "surface")
    xyz = np.frombuffer(base64.b64decode(wing["data"]), "<f4").reshape(len(frames), wing["n"], 3)
    assert np.all(xyz[:, :, 2] > 0)  # altitude up in the viewer's frame
    names = {s["name"] for s in data["series"]["signals"]}
    assert {"tension_A+", "alpha", "euler_angles[0]"} <= names
    alpha = next(s for s in data["series"]["signals"] if s["name"] == "alpha")
    assert alpha["unit"] == "deg"
    assert data["series"]["panels"]  # the problem's panels
    rows = dict(data["summary"])
    assert rows["objective"] == "12.5" and rows["period [s]"] == "3.2"
    assert data["warnings"] == []


def test_summary_rows_and_warnings():
    summary = {
        "problem": "p",
        "success": False,
        "status": "Maximum_Iterations_Exceeded",
        "objective": float("nan"),
        "violations": [["tension_ground", 0.5]],
        "stats": {"iterations": 3000},
    }
    rows = dict(summary_rows(summary))
    assert rows["converged"] == "False" and rows["IPOPT iterations"] == "3000"
    assert rows["objective"] == "nan" and rows["worst violation: tension_ground"] == "0.5"
    traj = lk.Trajectory(
        np.arange(2.0), np.zeros((2, 1)), ["x"], 1.0, {}, {}, status="ground_contact", message="hit"
    )
    warnings = summary_warnings(summary, traj)
    assert any("did not converge" in w for w in warnings) and any("ground_contact" in w for w in warnings)


@pytest.mark.parametrize("model", list(RUNS))
def test_gif_of_every_model(runs, model, tmp_path):
    from PIL import Image

    _, traj = runs[model]
    scene = build_scene(traj, max_frames=3)
    path = animate_scene(scene, tmp_path / "anim", fmt="gif", dpi=40)
    assert path.suffix == ".gif"
    with Image.open(path) as im:
        assert im.n_frames == scene.n_frames
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert np.any(first != last)  # the vehicle moved between the first and last frame


@pytest.mark.skipif(not ffmpeg_available(), reason="ffmpeg not on the PATH: MP4 cannot be written here")
def test_mp4(runs, tmp_path):
    _, traj = runs["kite_acrobat"]
    path = animate_scene(build_scene(traj, max_frames=4), tmp_path / "anim", fmt="mp4", dpi=40)
    assert path.suffix == ".mp4" and path.read_bytes()[4:8] == b"ftyp"


def test_mp4_without_ffmpeg_is_refused(runs, tmp_path, monkeypatch):
    import laksa_ocp.animation as animation

    monkeypatch.setattr(animation.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match="ffmpeg"):
        animation.animate_scene(build_scene(runs["kite_acrobat"][1], max_frames=3), tmp_path / "a", fmt="mp4")
    assert animation.default_format() == "gif"


def test_cli_report_no_report_and_animate(tmp_path, capsys):
    out = tmp_path / "acro"
    assert (
        main(
            ["simulate", "kite_acrobat/example", "--out", str(out), "--end", "1", "--no-plots", "--no-report"]
        )
        == 0
    )
    assert not (out / "report.html").exists()
    assert main(["report", str(out), "--animate", "--frames", "3"]) == 0
    text = capsys.readouterr().out
    assert (out / "report.html").stat().st_size > 1000 and "report.html" in text
    assert any((out / f"animation.{ext}").exists() for ext in ("gif", "mp4"))
    assert report_folder(out, tmp_path / "other.html").exists()
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_cli_prints_the_report_at_its_final_place(tmp_path, capsys):
    """simulate writes into a staged folder; the paths it prints are the committed ones."""
    out = tmp_path / "acro"
    args = ["simulate", "kite_acrobat/example", "--out", str(out), "--end", "1", "--no-plots"]
    assert main([*args, "--animate", "--frames", "3"]) == 0
    lines = capsys.readouterr().out.splitlines()
    heads = ("  report ", "  animation ")
    shown = {ln.split()[0]: Path(ln.split()[1]) for ln in lines if ln.startswith(heads)}
    assert set(shown) == {"report", "animation"}, lines
    assert shown["report"] == out / "report.html" and shown["report"].exists()
    assert shown["animation"].parent == out and shown["animation"].exists()


def test_report_of_a_large_system_keeps_its_panels(runs, tmp_path):
    from laksa_ocp.plotting import Panel
    from laksa_ocp.report.page import MAX_SERIES

    _, traj = runs["kite_elastic"]
    panels = [Panel("tensions", ("kite2_tension", "tether1_tensions[0]"))]
    _, data = _page_data(write_report(tmp_path / "r.html", traj, panels=panels, max_frames=10))
    names = [s["name"] for s in data["series"]["signals"]]
    assert len(names) <= MAX_SERIES
    assert data["series"]["panels"] == [
        {"title": "tensions", "signals": ["kite2_tension", "tether1_tensions[0]"]}
    ]
    assert names[:2] == ["kite2_tension", "tether1_tensions[0]"]
