"""The command line, run as a user would (through main())."""

from __future__ import annotations

import json

import numpy as np

import laksa_ocp as lk
from laksa_ocp.cli import main


def test_trim_prints_physical_equilibrium_and_modes(capsys, tmp_path):
    out_json = tmp_path / "eq.json"
    assert main(["trim", "kite_surf", "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "gamma" in text and "deg" in text and "tension_A+" in text and " N" in text
    assert "UNSTABLE" in text and "dominant states" in text
    data = json.loads(out_json.read_text())
    assert np.isclose(data["y"][1], 0.3212731309205423, atol=1e-9)


def test_trim_with_override(capsys):
    assert main(["trim", "kite_surf", "--set", "environment.wind_speed=9"]) == 0
    assert "airspeed                     9.000000 m/s" in capsys.readouterr().out


def test_simulate_writes_results_and_figure_panels(capsys, tmp_path):
    out = tmp_path / "pu"
    assert main(["simulate", "kite_surf/pull_up", "--out", str(out), "--end", "1.0"]) == 0
    text = capsys.readouterr().out
    assert str(out.resolve()) in text and "completed" in text
    for panel in ("fig3a_power_ratio", "fig3b_attitude", "fig3c_position", "fig3d_tensions"):
        assert (out / f"{panel}.png").stat().st_size > 1000
    traj = lk.Trajectory.load(out / "trajectory.npz")
    assert traj.units["tension_A+"] == "N" and np.isclose(traj.tau[-1], 1.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"


def test_bad_input_is_a_clear_error(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("not [ toml")
    assert main(["simulate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "TOML" in err
    assert main(["trim", "kite_surf", "--set", "kite.mass=-1"]) == 2
    assert "kite.mass" in capsys.readouterr().err


def test_list_and_info(capsys):
    assert main(["list"]) == 0
    assert "kite_surf/pull_up" in capsys.readouterr().out
    assert main(["info", "kite_surf/steering"]) == 0
    out = capsys.readouterr().out
    assert "nu" in out and "power_ratio" in out
