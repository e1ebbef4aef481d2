"""``simulate --csv`` and ``identify`` on the command line, run through main()."""

from __future__ import annotations

import json

from laksa_ocp.cli import main
from laksa_ocp.flight_data import read_flight_csv
from laksa_ocp.inputs.parameters import load_parameters
from laksa_ocp.problems import load_problem

CONTROLS = "power_ratio,bar_angle,power_ratio_rate,bar_angle_rate"


def test_simulate_csv_then_identify(capsys, tmp_path):
    csv = tmp_path / "flight.csv"
    args = ["simulate", "kite_surf/steering", "--out", str(tmp_path / "sim"), "--end", "1.3", "--no-plots"]
    assert main([*args, "--csv", str(csv), "--csv-signals", f"euler_angles,tension_B+,{CONTROLS}"]) == 0
    assert "Flight data written" in capsys.readouterr().out
    header = csv.read_text().splitlines()[0].split(",")
    assert header[:4] == [
        "time [s]",
        "euler_angles[0] [rad]",
        "euler_angles[1] [rad]",
        "euler_angles[2] [rad]",
    ]
    assert "tension_B+ [N]" in header and "bar_angle_rate [rad/s]" in header
    data = read_flight_csv(csv)
    assert data.duration > 2.0  # 1.3 tau of 1.56 s

    out_json = tmp_path / "id.json"
    code = main(
        [
            "identify",
            "kite_surf/steering",
            "--data",
            str(csv),
            "--free",
            "aero.Clbeta",
            "--signals",
            "euler_angles[0],euler_angles[2],tension_B+",
            "--noise",
            "euler_angles=0.5deg",
            "--noise",
            "tension_B+=2%",
            "--start",
            "aero.Clbeta=1.0",
            "--json",
            str(out_json),
            "--out",
            str(tmp_path / "id"),
        ]
    )
    text = capsys.readouterr().out
    assert code == 0, text
    assert "aero.Clbeta" in text and "converged" in text
    doc = json.loads(out_json.read_text())
    est = doc["parameters"]["aero.Clbeta"]
    # noise-free data made with 1.24: recovered up to the pull of the weak prior centred
    # on the start (1.0), which the data outweigh by far more than 100 to 1 here
    assert abs(est["estimate"] - 1.24) < 0.01 * 1.24
    assert 0 < est["std"] < 0.1
    prob = load_problem("kite_surf/steering")
    loaded = load_parameters(tmp_path / "id" / "identified.toml", prob.model.parameters)
    assert loaded["aero.Clbeta"] == est["estimate"]
    assert loaded["aero.Cnbeta"] == prob.parameters["aero.Cnbeta"]
    assert (tmp_path / "id" / "residuals.png").stat().st_size > 10_000


def test_identify_bad_input_is_a_clear_error(capsys, tmp_path):
    csv = tmp_path / "f.csv"
    csv.write_text("time [s],euler_angles[0] [rad]\n0,0.1\n0.02,0.1\n0.04,0.1\n")
    code = main(
        ["identify", "kite_surf", "--data", str(csv), "--free", "aero.Clbeta", "--signals", "euler_angles[0]"]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "f.csv" in err and "power_ratio" in err  # the unrecorded control is named
    assert main(["identify", "kite_surf", "--data", str(csv), "--free", "aero.nothing"]) == 2
    assert "aero.nothing" in capsys.readouterr().err


def test_simulate_csv_with_a_law_is_refused_before_any_work(capsys, tmp_path):
    """--csv is not written for a flown law: refused as bad input (exit 2), never dropped."""
    code = main(
        ["simulate", "kite_surf/steering", "--law", str(tmp_path / "none"), "--csv", str(tmp_path / "f.csv")]
    )
    assert code == 2
    assert "--csv" in capsys.readouterr().err
    assert not (tmp_path / "f.csv").exists()
