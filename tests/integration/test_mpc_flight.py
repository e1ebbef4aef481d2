"""The tracking NMPC flying the KiteSurf optimal orbit (``kite_surf/optimal_steering``,
one coarse solve of 16 intervals for the module), through ``laksa-ocp simulate
--feedback mpc`` and the Python API.

The orbit is open-loop unstable (a deviation grows ~1e7 over one period, see
``test_optimal_law.py``): flying it at all needs the feedback to work.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.ocp.flight import FlightOptions
from laksa_ocp.ocp.mpc import MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import mpc_run
from laksa_ocp.ocp.reference import OptimalOrbit

PROBLEM = "kite_surf/optimal_steering"


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    prob = lk.load_problem(PROBLEM)
    sol = prob.solve(intervals=16)
    assert sol.success, sol.status
    folder = sol.save(tmp_path_factory.mktemp("mpc") / "sol")
    return prob, sol, folder


def _fly(folder, out, *extra: str) -> int:
    argv = ["simulate", PROBLEM, "--law", str(folder), "--out", str(out), "--no-plots", "--feedback", "mpc"]
    return main([*argv, *extra])


def test_cli_mpc_flight_keeps_the_bounds_and_tracks_the_orbit(solved, tmp_path, capsys):
    """A quarter period on the nominal plant with the decisions limited to 1.5 times
    their optimal peak: every step solved, every declared bound and limit kept, the
    orbit tracked (the deviation is the sampling's: decisions held over ts = T/64
    against the OCP's piecewise-constant decisions on 16 intervals)."""
    prob, sol, folder = solved
    out = tmp_path / "fly"
    assert _fly(folder, out, "--periods", "0.25", "--peak-limit", "1.5", "--disturbance-gain", "0") == 0
    text = capsys.readouterr().out
    assert "NMPC: N = 10 samples" in text and "failed steps: 0" in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["feedback"] == "mpc" and summary["status"] == "completed"
    assert summary["disturbance_gain"] == 0.0
    assert summary["periods"] == pytest.approx(0.25)
    assert summary["failed_steps"] == 0 and summary["steps"] == 16
    assert summary["max_tracking_error"] < 5e-2
    # soft state/output bounds: the slack penalty keeps them to well under 1 % of scale
    worst = summary["worst_violation"]
    assert worst is None or worst["relative"] < 1e-2, worst
    with open(out / "mpc_steps.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == summary["steps"] and {r["status"] for r in rows} == {"solved"}
    orbit = OptimalOrbit.from_solution(sol)
    for j, name in enumerate(orbit.chains.decision_names[i] for i in orbit.free_decisions):
        si = orbit.model.si_factor(orbit.chains.quantity(name), orbit.p)
        peak = 1.5 * np.max(np.abs(orbit.nodes.V[:, orbit.free_decisions[j]])) * abs(si)
        applied = np.array([float(r[name]) for r in rows])
        assert np.all(np.abs(applied) <= peak * (1 + 1e-12)), name  # hard limits
    traj = lk.Trajectory.load(out / "trajectory.npz")
    assert traj.t[-1] == pytest.approx(0.25 * sol.period)


def test_cli_refuses_mpc_options_without_mpc(solved, tmp_path, capsys):
    _, _, folder = solved
    argv = ["simulate", PROBLEM, "--law", str(folder), "--out", str(tmp_path / "x"), "--no-plots"]
    assert main([*argv, "--horizon", "5"]) != 0
    assert "--horizon: options of --feedback mpc" in capsys.readouterr().err
    assert main([*argv, "--feedback", "lqr", "--peak-limit", "2"]) != 0
    assert "--peak-limit" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: N >= 1
        main([*argv, "--feedback", "mpc", "--horizon", "0"])
    assert exc.value.code == 2 and "--horizon: expected an integer >= 1" in capsys.readouterr().err
    assert main([*argv, "--disturbance-gain", "0"]) != 0
    assert "--disturbance-gain: options of --feedback mpc" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: 0 <= A <= 1
        main([*argv, "--feedback", "mpc", "--disturbance-gain", "1.5"])
    assert exc.value.code == 2 and "expected a number in [0, 1], got '1.5'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.slow
def test_nominal_flight_matches_the_ocp(solved):
    """One period nominal: the mean objective within 1 % of the OCP's (the issue's 5 %;
    -0.02 % measured on a 20-interval solution) and a small deviation."""
    prob, sol, _ = solved
    orbit = OptimalOrbit.from_solution(sol)
    ctrl = TrackingMpc(orbit, MpcOptions(), prob.ocp.spec.bounds)
    rep = mpc_run(ctrl, 1, options=FlightOptions(rtol=1e-7, atol=1e-9))
    assert rep.trajectory.completed and not rep.failed_steps
    assert rep.mean_objective == pytest.approx(rep.ocp_objective, rel=1e-2)
    assert rep.max_error < 5e-2
