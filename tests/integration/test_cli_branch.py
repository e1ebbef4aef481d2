"""``laksa-ocp branch``, run as a user would (through main()), on a problem that
extends a bundled branch with an interpreted kernel (compiling it would dominate)."""

from __future__ import annotations

import csv
import json

from laksa_ocp.cli import main


def _problem(tmp_path):
    f = tmp_path / "power_ratio.toml"
    f.write_text('extends = "kite_surf/branch_power_ratio"\n\n[branch]\noptions = { compile = false }\n')
    return str(f)


def test_branch_writes_table_json_and_plots(capsys, tmp_path):
    out, table = tmp_path / "out", tmp_path / "table.csv"
    assert main(["branch", _problem(tmp_path), "--out", str(out), "--csv", str(table)]) == 0
    text = capsys.readouterr().out
    assert "Hopf at power_ratio = 0.9" in text and "rad/s" in text
    with open(table) as fh:
        rows = list(csv.reader(fh))
    head = rows[0]
    assert head[:3] == ["point", "power_ratio [-]", "varphi [rad]"]
    assert "altitude [m]" in head and "tension_A+ [N]" in head and "eig1_re [1/s]" in head
    assert "hopf" in [r[0] for r in rows[1:]]
    assert (out / "branch.csv").read_text() == table.read_text()
    data = json.loads((out / "branch.json").read_text())
    assert data["status"] == "completed" and [b["kind"] for b in data["bifurcations"]] == ["hopf"]
    for panel in ("attitude", "eigenvalues"):
        assert (out / f"{panel}.png").stat().st_size > 1000


def test_branch_param_overrides_the_section(capsys, tmp_path):
    out = tmp_path / "o"
    args = ["branch", _problem(tmp_path), "--param", "power_ratio=0.4:0.6", "--out", str(out), "--no-plots"]
    assert main(args) == 0
    data = json.loads((out / "branch.json").read_text())
    values = data["columns"]["power_ratio [-]"]
    assert values[0] == 0.4 and values[-1] == 0.6 and not data["bifurcations"]


def test_branch_bad_input_exits_2(capsys, tmp_path):
    prob = _problem(tmp_path)
    bad = ("power_ratio", "power_ratio=0.4", "nope=0:1", "power_ratio=1:1", "environment.wind_speed=-1:3")
    for param in bad:
        assert main(["branch", prob, "--param", param, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error:"), param
