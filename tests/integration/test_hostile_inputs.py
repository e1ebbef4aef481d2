"""Property-based checks: whatever a user types (CLI flags, ``--set`` values, problem
files, damaged result files), the outcome is a clear error or a valid result, never an
uncaught exception and never a run without end.

"Clear error" is an exit code 2 or 3 with one line on stderr (the CLI) or a
:class:`~laksa_ocp.exceptions.LaksaError` (the Python API). Example counts are small and
the targets cheap (argument checks run before any work; the simulations that are valid
inputs are short and bounded by ``--time-limit``) so the whole module takes well under a
minute.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import laksa_ocp as lk
from laksa_ocp.cli import _apply_sets, main
from laksa_ocp.exceptions import LaksaError, ResultFileError

FAST = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

#: numbers as a user may type them, and things that are not numbers
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**12), 10**12).map(str),
    st.sampled_from(["", "abc", "1e309", "-0", "0x10", " 3 ", "1_000", "nan", "-inf", "1e-300"]),
)


def _run(argv: list[str], capsys) -> tuple[int, list[str]]:
    """``main(argv)``: exit code and stderr lines (argparse errors exit through SystemExit)."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    return rc, err


def _clear(rc: int, err: list[str], *names: str) -> None:
    assert rc in (0, 2, 3), (rc, err)
    if rc == 2:
        assert len(err) == 1 and any(n in err[0] for n in names), err


@pytest.fixture(scope="module")
def afile():
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "afile"
        path.write_text("precious")
        yield path


@settings(FAST, max_examples=10)
@given(value=NUMBER_TEXT)
def test_simulate_end_is_a_clear_error_or_a_bounded_run(value, capsys, tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "o"
    argv = ["simulate", "kite_acrobat/example", "--end", value, "--time-limit", "0.5", "--no-plots"]
    rc, err = _run([*argv, "--out", str(out)], capsys)
    _clear(rc, err, "--end")
    try:
        v = float(value)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        assert rc == 2 and "--end" in err[0]
    if rc == 0:
        traj = lk.Trajectory.load(out / "trajectory.npz")
        assert traj.completed and np.all(np.isfinite(traj.y))


@FAST
@given(flag=st.sampled_from(["--intervals", "--degree", "--refine"]), value=NUMBER_TEXT)
def test_optimize_grid_flags_are_checked_before_the_output_and_the_solve(flag, value, capsys, afile):
    # a valid value passes the flag check and then meets the output check (an existing
    # file), which comes before any work: either way exit 2 at once
    rc, err = _run(["optimize", "kite_surf/optimal_steering", flag, value, "--out", str(afile)], capsys)
    assert rc == 2 and len(err) == 1, err
    assert flag in err[0] or "existing file" in err[0], err
    assert afile.read_text() == "precious"


@FAST
@given(
    flag=st.sampled_from(["--periods", "--state-weight", "--input-weight"]),
    value=NUMBER_TEXT,
)
def test_law_flags_are_checked_before_reading_the_law(flag, value, capsys, tmp_path_factory):
    missing = tmp_path_factory.mktemp("law") / "none"
    rc, err = _run(["simulate", "kite_surf/optimal_steering", "--law", str(missing), flag, value], capsys)
    assert rc == 2 and len(err) == 1, err
    assert flag in err[0] or "no such folder" in err[0], err


@pytest.fixture(scope="module")
def surf():
    return lk.load_problem("kite_surf")


PARAMETER_KEYS = st.sampled_from(
    ["environment.wind_speed", "kite.mass", "lines.length", "environment.nope", "", "=", " kite.mass "]
)


@FAST
@given(items=st.lists(st.tuples(PARAMETER_KEYS, NUMBER_TEXT), min_size=1, max_size=3))
def test_set_overrides_are_checked_against_the_schema(items, surf):
    sets = [f"{k}={v}" for k, v in items]
    try:
        prob = _apply_sets(lk.load_problem("kite_surf"), sets)
    except LaksaError as exc:
        assert str(exc).count("\n") == 0
        return
    specs = {s.name: s for s in surf.parameters.specs}
    for k, _ in items:
        spec = specs[k.strip()]
        v = prob.parameters[spec.name]
        assert math.isfinite(v) and spec.minimum <= v <= spec.maximum


#: hostile TOML values
TOML_VALUES = st.sampled_from(
    [
        "nan",
        "inf",
        "-inf",
        "0",
        "-1",
        "0.5",
        "1e308",
        "3",
        "100000000",
        '"text"',
        "[]",
        "[nan]",
        "[0.0, 1.0]",
        "[0.5]",
        "true",
        '{ value = nan, unit = "s" }',
        '{ value = -1.0, unit = "tau" }',
        '{ value = 0.0, unit = "s" }',
        '{ value = 1.0, unit = "parsec" }',
        '{ value = 2.0, unit = "tau" }',
        '["no_such_signal"]',
        '["position_G[7]"]',
        '["position_G"]',
    ]
)

#: (table, key) of problem-file entries a user edits
TOML_KEYS = st.sampled_from(
    [
        ("simulation", "end"),
        ("simulation", "step"),
        ("simulation", "rtol"),
        ("ocp.collocation", "intervals"),
        ("ocp.collocation", "degree"),
        ("ocp.homotopy", "stages"),
        ("ocp.homotopy", "tracking_weight"),
        ("ocp.homotopy", "coarse_intervals"),
        ("ocp.homotopy", "coarse_degree"),
        ("ocp.refinement", "passes"),
        ("ocp.refinement", "tolerance"),
        ("ocp.solver", "max_iter"),
        ("ocp.solver", "tol"),
        ("control.signals.power_ratio", "rise"),
        ("model.set", '"environment.wind_speed"'),
        ("plots", "signals"),
        ("ocp.objective", "projection"),
        ("initial_state", "laksa_state"),
    ]
)


def _problem_text(table: str, key: str, value: str) -> str:
    if table == "control.signals.power_ratio":
        return (
            'extends = "kite_surf/pull_up"\n[control]\nlaw = "open_loop"\n[control.signals.power_ratio]\n'
            f'shape = "tanh_ramp"\ninitial = 0.5\nfinal = 0.75\nstart = {{ value = 8.0, unit = "s" }}\n'
            f"{key} = {value}\n"
        )
    head = 'extends = "kite_surf/optimal_steering"\n'
    if table == "plots":
        return head + f'[[plots]]\nname = "p"\n{key} = {value}\n'
    if table == "ocp.objective":
        return head + f'[[ocp.objective]]\nterm = "mean_output"\noutput = "line_pull"\n{key} = {value}\n'
    if table == "initial_state":
        # a valid 11-entry state with one entry replaced
        state = ["0.23", "0.31", "0.1", "-0.07", "0.0", "0.0", "-0.03", "0.09", "0.0", "0.0", "-0.01"]
        state[0] = value
        return head + f'[initial_state]\nfrom = "laksa_state"\n{key} = [{", ".join(state)}]\n'
    if table == "model.set":
        return head + f'[model]\nname = "kite_surf"\n[model.set]\n{key} = {value}\n'
    return head + f"[{table}]\n{key} = {value}\n"


@settings(max_examples=60, deadline=None)
@given(entry=TOML_KEYS, value=TOML_VALUES)
def test_problem_reader_gives_a_clear_error_or_a_valid_problem(entry, value):
    table, key = entry
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "hostile.toml"
        path.write_text(_problem_text(table, key, value))
        try:
            prob = lk.load_problem(path)
        except LaksaError as exc:
            assert "hostile.toml" in str(exc) or "key" in str(exc), str(exc)
            return
    # a problem that loads has usable numbers
    assert math.isfinite(prob.tau_end) and prob.tau_end > 0
    assert math.isfinite(prob.tau_step) and prob.tau_step > 0
    assert np.all(np.isfinite(prob.p))
    if prob.initial["from"] == "laksa_state":
        assert np.all(np.isfinite(prob.initial["laksa_state"]))
    if prob.ocp is not None:
        spec = prob.ocp.spec
        assert 1 <= spec.collocation.intervals <= 5000 and 1 <= spec.collocation.degree <= 9
        assert all(math.isfinite(s) and 0 <= s <= 1 for s in spec.homotopy.stages)
        assert spec.solver.max_iter >= 1 and spec.solver.tol > 0
    for panel in prob.plots:
        assert panel.signals


@pytest.fixture(scope="module")
def saved_trajectory():
    prob = lk.load_problem("kite_acrobat/example")
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "t.npz"
        prob.simulate(end=0.5).save(path)
        yield path.read_bytes()


@FAST
@given(
    how=st.sampled_from(["truncate", "flip", "zero"]),
    cut=st.floats(0.0, 1.0),
    hits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 7)), min_size=1, max_size=8),
)
def test_damaged_trajectory_files_read_back_or_fail_clearly(how, cut, hits, saved_trajectory):
    raw = bytearray(saved_trajectory)
    if how == "truncate":
        raw = raw[: int(cut * (len(raw) - 1))]
    else:
        for where, bit in hits:
            i = int(where * (len(raw) - 1))
            raw[i] = 0 if how == "zero" else raw[i] ^ (1 << bit)
    fd, name = tempfile.mkstemp(suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(bytes(raw))
        try:
            traj = lk.Trajectory.load(name)
        except ResultFileError as exc:
            assert name in str(exc)
            return
        assert len(traj.tau) == traj.y.shape[0]
    finally:
        os.unlink(name)
