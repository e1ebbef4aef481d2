"""Problem files that extend another (``extends = ...``)."""

from __future__ import annotations

import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.inputs.problem import merge_tables


def test_merge_replaces_keys_of_a_section_as_a_whole():
    base = {
        "ocp": {"horizon": {"fixed": 1.0}, "homotopy": {"stages": [0, 1], "warm_start": False}, "x": 1},
        "about": {"title": "a"},
    }
    over = {"ocp": {"horizon": {"lower": 0.5, "upper": 2.0}}, "about": {"title": "b"}}
    merged = merge_tables(base, over)
    assert merged["ocp"]["horizon"] == {"lower": 0.5, "upper": 2.0}  # no stale 'fixed'
    assert merged["ocp"]["homotopy"] == base["ocp"]["homotopy"] and merged["ocp"]["x"] == 1
    assert merged["about"] == {"title": "b"}
    assert base["ocp"]["horizon"] == {"fixed": 1.0}  # inputs untouched


def test_extends_a_bundled_problem_by_name(tmp_path):
    f = tmp_path / "longer.toml"
    f.write_text('extends = "kite_surf/pull_up"\n[simulation]\nend = { value = 2.0, unit = "tau" }\n')
    base, derived = lk.load_problem("kite_surf/pull_up"), lk.load_problem(f)
    assert derived.model.name == base.model.name
    assert derived.p.tolist() == base.p.tolist()
    assert derived.tau_end == pytest.approx(2.0) and base.tau_end != pytest.approx(2.0)


def test_extends_errors_name_the_file_and_key(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('extends = "kite_surf/no_such_problem"\n')
    with pytest.raises(ProblemError, match=r"bad\.toml.*extends.*no problem called"):
        lk.load_problem(f)
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('extends = "b.toml"\n')
    b.write_text('extends = "a.toml"\n')
    with pytest.raises(ProblemError, match="circular extends"):
        lk.load_problem(a)
