"""Safe writing and reading of results: staged folders, strict JSON, clear errors on
unreadable files, the physical checks of results."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import LaksaError, ResultFileError
from laksa_ocp.ocp.solve import load_solution
from laksa_ocp.output import (
    OutputError,
    StagedFolder,
    check_output_file,
    check_output_folder,
    json_text,
    write_json,
)
from laksa_ocp.physical import axial_joint_forces, physical_warnings


def _strict(text: str):
    """json.loads refusing NaN/Infinity tokens."""

    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=refuse)


def _folder_with(path, text: str):
    path.mkdir(parents=True, exist_ok=True)
    (path / "summary.json").write_text(text)
    return path


def test_good_result_replaces_the_previous_one(tmp_path):
    target = _folder_with(tmp_path / "out", "old")
    with StagedFolder(target) as staged:
        (staged.path / "summary.json").write_text("new")
        assert staged.commit(good=True) == target
    assert (target / "summary.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no staging leftovers


def test_failed_result_is_kept_beside_the_good_one(tmp_path):
    target = _folder_with(tmp_path / "out", "good")
    with StagedFolder(target) as staged:
        (staged.path / "summary.json").write_text("failed")
        dest = staged.commit(good=False)
    assert dest == tmp_path / "out.failed"
    assert (target / "summary.json").read_text() == "good"
    assert (dest / "summary.json").read_text() == "failed"
    # a later good result replaces the good one and clears the stale failed one
    with StagedFolder(target) as staged:
        (staged.path / "summary.json").write_text("better")
        staged.commit(good=True)
    assert (target / "summary.json").read_text() == "better"
    assert not dest.exists()


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_interrupted_writing_leaves_the_previous_result(tmp_path, error):
    target = _folder_with(tmp_path / "out", "good")
    with pytest.raises(error), StagedFolder(target) as staged:
        (staged.path / "summary.json").write_text("half")
        raise error()
    assert (target / "summary.json").read_text() == "good"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_output_paths_are_checked_before_any_work(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("precious")
    for bad in (afile, afile / "below", "/proc/laksa", "/sys/laksa/x"):
        with pytest.raises(OutputError, match="output folder"):
            check_output_folder(bad)
    with pytest.raises(OutputError, match="is a folder"):
        check_output_file(tmp_path)
    assert afile.read_text() == "precious"
    assert check_output_folder(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"


def test_json_is_strict_and_names_the_non_finite_values(tmp_path):
    data = {"a": 1.0, "b": float("nan"), "c": [1.0, float("inf")], "d": {"e": np.float64(-np.inf)}}
    back = _strict(json_text(data))
    assert back["a"] == 1.0 and back["b"] is None and back["c"] == [1.0, None] and back["d"]["e"] is None
    assert back["non_finite"]["b"] == "nan" and back["non_finite"]["c[1]"] == "inf"
    assert back["non_finite"]["d.e"] == "-inf"
    path = write_json(tmp_path / "missing" / "folder" / "x.json", data)  # parents are created
    assert _strict(path.read_text()) == back


def _solution_folder(tmp_path):
    """A folder shaped like a saved solution (real file formats, tiny arrays)."""
    folder = tmp_path / "sol"
    folder.mkdir()
    traj = lk.Trajectory(
        tau=np.linspace(0, 1, 3),
        y=np.zeros((3, 2)),
        state_names=["a", "b"],
        time_scale=1.0,
        signals={"a": np.zeros(3)},
        units={"a": "m"},
    )
    traj.save(folder / "trajectory.npz")
    np.savez(
        folder / "nodes.npz", X=np.zeros((2, 2, 4)), XN=np.zeros(2), V=np.zeros((2, 1)), T=1.0, problem="p"
    )
    (folder / "summary.json").write_text(json.dumps({"problem": "p", "success": True}))
    return folder


def test_trajectory_warnings_are_saved(tmp_path):
    traj = lk.Trajectory(
        tau=np.linspace(0, 1, 2),
        y=np.zeros((2, 1)),
        state_names=["a"],
        time_scale=1.0,
        signals={"a": np.array([0.0, math.nan])},
        units={"a": "m"},
        meta={"x": math.inf},
        warnings=["tension_A is compressive"],
    )
    back = lk.Trajectory.load(traj.save(tmp_path / "t.npz"))
    assert back.warnings == ["tension_A is compressive"] and not back.plausible
    assert back.meta["x"] is None  # strict JSON metadata inside the archive


def test_saved_solution_reads_back(tmp_path):
    saved = load_solution(_solution_folder(tmp_path))
    assert saved.problem == "p" and saved.nodes.T == 1.0 and len(saved.trajectory) == 3


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.mark.parametrize(
    ("damage", "file", "what"),
    [
        (lambda f: _truncate(f / "nodes.npz"), "nodes.npz", "unreadable"),
        (lambda f: _truncate(f / "trajectory.npz"), "trajectory.npz", "unreadable"),
        (lambda f: (f / "summary.json").write_text('{"success": tr'), "summary.json", "not valid JSON"),
        (lambda f: (f / "summary.json").write_text("[1, 2]"), "summary.json", "JSON object"),
        (lambda f: np.savez(f / "nodes.npz", A=np.zeros(3)), "nodes.npz", "missing X, XN, V, T"),
        (lambda f: np.savez(f / "trajectory.npz", A=np.zeros(3)), "trajectory.npz", "metadata"),
        (lambda f: (f / "trajectory.npz").write_text("hello"), "trajectory.npz", "unreadable"),
        (lambda f: (f / "nodes.npz").unlink(), "nodes.npz", "missing"),
    ],
)
def test_damaged_saved_files_give_errors_naming_the_file(tmp_path, damage, file, what):
    folder = _solution_folder(tmp_path)
    damage(folder)
    with pytest.raises(ResultFileError, match=what) as info:
        load_solution(folder)
    assert file in str(info.value)
    assert isinstance(info.value, LaksaError)


def test_trajectory_load_errors(tmp_path):
    with pytest.raises(ResultFileError, match="none.npz: missing"):
        lk.Trajectory.load(tmp_path / "none.npz")
    with pytest.raises(ResultFileError, match="no such folder"):
        load_solution(tmp_path / "nothing")


def test_physical_warnings():
    assert physical_warnings({"tension_A": 10.0, "altitude": 5.0}) == []
    (w,) = physical_warnings({"tension_A": -1.0, "tension_B": 10.0})
    assert "tension_A is compressive" in w
    (w,) = physical_warnings({"tension_A": 0.0, "tension_B": 10.0})
    assert "tension_A is slack" in w
    assert physical_warnings({"tension_A": np.array([1.0, 0.0, 2.0])}, slack=False) == []
    (w,) = physical_warnings({"altitude": np.array([1.0, -0.5])}, times=np.array([0.0, 2.0]))
    assert "below the ground" in w and "t = 2 s" in w
    (w,) = physical_warnings({"tension_A": 1.0}, state=np.array([0.0, math.nan]))
    assert "non-finite values in state" in w


def test_physical_warnings_name_every_non_finite_output():
    series = {"a": np.ones(4), "b": np.array([1.0, math.inf, 2.0]), "c": np.array([[1.0, math.nan]])}
    (w,) = physical_warnings(series)
    assert w == "non-finite values in b, c"
    # opposite infinities (a NaN sum) and an overflowing sum of finite values
    (w,) = physical_warnings({"a": math.inf, "b": -math.inf})
    assert w == "non-finite values in a, b"
    assert physical_warnings({"a": np.full(3, 1e308), "b": 1e308}) == []


def test_physical_warnings_of_long_series_as_of_short_ones():
    """Long series are checked by their sums, short ones joined: the same findings."""
    with_nan = np.ones(1000)
    with_nan[700] = math.nan
    (w,) = physical_warnings({"a": np.ones(1000), "b": with_nan, "c": 2.0, "d": np.ones(3)})
    assert w == "non-finite values in b"
    assert physical_warnings({"a": np.full(1000, 1e308), "b": np.ones(5)}) == []  # sum overflows
    # a nan in a tension: named, and its minimum and peak taken over the other values
    tension = np.linspace(5.0, -1.0, 1000)
    tension[3] = math.nan
    non_finite, compressive = physical_warnings({"tension_A": tension}, times=np.arange(1000.0))
    assert non_finite == "non-finite values in tension_A"
    assert "tension_A is compressive (minimum -1 N < 0)" in compressive
    # the peak of the tensions ignores the nan: 1e-12 N is slack beside 2 N
    found = physical_warnings({"tension_A": np.array([math.nan, 2.0]), "tension_B": np.array([1e-12, 1.0])})
    assert found == ["non-finite values in tension_A", "tension_B is slack (minimum 1e-12 N)"]


def test_axial_forces_of_a_rod_tether_have_the_sign_of_the_load():
    # two rods straight up from the anchor; pulled up at every joint: tension
    nodes = np.array([0, 0, 0, 0, 0, 1, 0, 0, 2], float)
    pull = np.array([0, 0, 5, 0, 0, 4, 0, 0, 3], float)
    out = axial_joint_forces({"tether_forces": pull, "node_positions": nodes})
    assert [round(float(v), 12) for v in out.values()] == [5.0, 4.0, 3.0]
    push = axial_joint_forces({"tether_forces": -pull, "node_positions": nodes})
    assert all(v < 0 for v in push.values())
    (w, *_) = physical_warnings({"tether_forces": -pull, "node_positions": nodes})
    assert "axial tether force at node 0 is compressive" in w
