"""Parametric NLPs and power curves (continuation in wind speed), on the point-mass
traction loop (20 intervals: a solve takes about a second)."""

from __future__ import annotations

import csv
import json

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.checks import ArgumentError
from laksa_ocp.cli import main
from laksa_ocp.ocp.collocation import Transcription, guess_from_samples
from laksa_ocp.ocp.power_curve import (
    WIND,
    CurvePoint,
    PowerCurve,
    cut_in_wind,
    power_curve,
    rated_wind,
    tension_bound,
    wind_values,
)
from laksa_ocp.ocp.problem_setup import sampled_guess, solve_problem
from laksa_ocp.ocp.reference import OptimalOrbit, saved_orbit
from laksa_ocp.ocp.solve import build_solver, load_solution, solve, structured_derivatives
from laksa_ocp.ocp.tvlqr import load_gains
from tests.conftest import TRACTION_LOOP_ONE_START

PROBLEM = TRACTION_LOOP_ONE_START


@pytest.fixture(scope="module")
def start():
    """The problem and its cold-started solution on a parametric NLP (at 10 m/s; its
    transcription's spec, with the phase fixed from the guess, is the one to rebuild)."""
    prob = lk.load_problem(PROBLEM)
    sol = solve_problem(prob, parametric=True)
    assert sol.success, sol.summary()
    return prob, sol


def _wind_index(prob) -> int:
    return list(prob.parameters).index(WIND)


def _at_wind(prob, wind: float) -> np.ndarray:
    p = prob.p.copy()
    p[_wind_index(prob)] = wind
    return p


def test_parametric_nlp_is_the_rebuilt_nlp_at_another_wind(start):
    """Cost, constraints, the structured Jacobian and Hessian of the parametric NLP at
    11 m/s equal those of an NLP built at 11 m/s (round-off: both evaluate the same
    expressions, one with the wind folded into constants)."""
    prob, sol = start
    tr = sol.transcription
    p11 = _at_wind(prob, 11.0)
    tr.set_parameters(p11)
    try:
        rebuilt = Transcription(prob.model, p11, tr.spec)
        sample, _ = sampled_guess(prob, prob.ocp)
        w = rebuilt.pack(guess_from_samples(rebuilt, prob.ocp.horizon_guess_tau, sample))
        lam = np.linspace(-1.0, 1.0, rebuilt.lbg.size)
        values = []
        for t in (tr, rebuilt):
            fg = ca.Function("fg", [t.nlp["x"], t.nlp["p"]], [t.nlp["f"], t.nlp["g"]])
            d = structured_derivatives(t)
            P = t.parameters(0.5, 1.0, w)
            f, g = fg(w, P)
            values.append([f, g, d["jac_g"](w, P)[1], d["hess_lag"](w, P, 1.0, lam), t.term_function(w)])
        for a, b in zip(*values, strict=True):
            a, b = np.asarray(ca.densify(a)), np.asarray(ca.densify(b))
            np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-10 * max(1.0, np.max(np.abs(b))))
    finally:
        tr.set_parameters(prob.p)


def test_parametric_resolve_reuses_the_solver_and_finds_an_optimum_of_the_rebuilt_nlp(start):
    """A re-solve at 11 m/s warm-started from the 10 m/s solution reuses the built
    solver (no build), and its optimum is a KKT point of an NLP rebuilt at 11 m/s: the
    rebuilt NLP's constraints hold and its Lagrangian is stationary there with the
    re-solve's multipliers, to the solver's tolerances (IPOPT tol 1e-8 on the scaled
    problem: stationarity asserted to 1e-6 relative to the cost gradient; constr_viol_tol
    1e-4 on the constraints). The loop has many nearly
    equal local optima, so two IPOPT runs (even from one start) need not meet the same
    one: the test checks the optimum, not a path."""
    prob, sol = start
    tr = sol.transcription
    solver, _ = build_solver(tr)
    again, seconds = build_solver(tr)
    assert again is solver and seconds == 0.0
    p11 = _at_wind(prob, 11.0)
    tr.set_parameters(p11)
    try:
        warm = solve(tr, sol.nodes, multipliers=sol.multipliers)
    finally:
        tr.set_parameters(prob.p)
    assert warm.success, warm.status
    rebuilt = Transcription(prob.model, p11, tr.spec)
    w = rebuilt.pack(warm.nodes)
    lam_x, lam_g = warm.multipliers
    P = rebuilt.parameters()
    x, p = rebuilt.nlp["x"], rebuilt.nlp["p"]
    grad_f, g = ca.Function("fg", [x, p], [ca.gradient(rebuilt.nlp["f"], x), rebuilt.nlp["g"]])(w, P)
    jac = structured_derivatives(rebuilt)["jac_g"](w, P)[1]
    stationarity = np.asarray(grad_f + jac.T @ lam_g + lam_x).ravel()
    assert np.max(np.abs(stationarity)) <= 1e-6 * np.max(np.abs(np.asarray(grad_f)))
    g = np.asarray(g).ravel()
    violation = np.max(np.maximum(rebuilt.lbg - g, g - rebuilt.ubg))
    assert violation <= 1e-4  # IPOPT's constr_viol_tol (absolute, unscaled constraints)
    terms = np.asarray(rebuilt.term_function(w)).ravel()
    assert terms[0] == pytest.approx(warm.objective, rel=1e-12)
    # a stronger wind pulls harder (traction grows with the wind speed squared)
    assert warm.objective > sol.objective


def test_power_curve_reports_a_failed_point_with_its_status(start):
    """At 1 m/s the loop cannot keep the tether taut: a single step there with no retry
    fails; the point is in the curve with IPOPT's status, not dropped, and the
    converged point beside it is unaffected."""
    prob, sol = start
    curve = power_curve(prob, [1.0, 11.0], start=sol, max_step=9.0, retries=0)
    assert [pt.wind for pt in curve.points] == [1.0, 11.0]
    failed, good = curve.points
    assert not failed.success and failed.status and failed.status != "not reached"
    assert failed.tried and failed.tried[-1][1] == failed.status
    assert good.success and good.max_tension > 0
    assert curve.converged == [good]


def test_wind_values_forms_and_errors():
    assert wind_values("4:6:1") == [4.0, 5.0, 6.0]
    assert wind_values("8,6") == [6.0, 8.0]
    for bad in ("4:3:1", "4:6", "a:b:c", "-1", "4:6:0"):
        with pytest.raises(ValueError, match="START:STOP:STEP"):
            wind_values(bad)


def test_cli_power_curve_writes_its_table(tmp_path):
    out = tmp_path / "curve"
    code = main(["power-curve", PROBLEM, "--wind", "9:11:1", "--out", str(out)])
    assert code == 0
    with (out / "power_curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["wind [m/s]"]) for r in rows] == [9.0, 10.0, 11.0]
    assert all(r["success"] == "True" for r in rows)
    tension = [float(r["max_tension [N]"]) for r in rows]
    assert tension == sorted(tension)  # more wind, more pull
    info = json.loads((out / "power_curve.json").read_text())
    assert info["parameter"] == WIND and len(info["points"]) == 3
    assert (out / "power_curve.png").is_file()
    for r in rows:
        folder = out / "points" / f"wind_{float(r['wind [m/s]']):06.2f}"
        assert (folder / "nodes.npz").is_file()
        fly = json.loads((folder / "point.json").read_text())
        assert fly["parameters"] == {WIND: float(r["wind [m/s]"])}
    # a point flies by its recorded command: its open-loop law completes a period
    folder = out / "points" / "wind_011.00"
    flown = tmp_path / "flown"
    args = ["simulate", PROBLEM, "--law", str(folder), "--set", f"{WIND}=11", "--out", str(flown)]
    assert main([*args, "--no-plots", "--no-report"]) == 0
    summary = json.loads((flown / "summary.json").read_text())
    # (the law's nominal model is at the point's 11 m/s: the --set changes nothing)
    assert summary["status"] == "completed" and WIND not in summary["plant"]
    # with TV-LQR: the controller's nominal model is the point's (11 m/s, not the problem
    # file's 10 m/s), so the plant at the point's wind needs no --set, and the gains
    # saved beside the law are those of the orbit at 11 m/s
    lqr = tmp_path / "lqr"
    args = ["simulate", PROBLEM, "--law", str(folder), "--feedback", "lqr", "--out", str(lqr)]
    assert main([*args, "--no-plots", "--no-report"]) == 0
    summary = json.loads((lqr / "summary.json").read_text())
    assert summary["status"] == "completed" and WIND not in summary["plant"]
    prob, orbit = saved_orbit(folder, PROBLEM)  # a test file: its stem is no bundled name
    assert prob.parameters[WIND] == 11.0 and orbit.p[_wind_index(prob)] == 11.0
    assert load_gains(folder, orbit) is not None
    at_file_wind = OptimalOrbit.from_saved(load_solution(folder), lk.load_problem(PROBLEM))
    assert at_file_wind.p[_wind_index(prob)] == 10.0
    assert load_gains(folder, at_file_wind) is None  # the gains were not built at 10 m/s


def test_problem_power_curve_checks_its_arguments():
    prob = lk.load_problem(PROBLEM)
    with pytest.raises(ArgumentError, match="winds"):
        prob.power_curve([8.0, -1.0])
    with pytest.raises(ArgumentError, match="retries"):
        prob.power_curve([8.0], retries=-1)
    with pytest.raises(KeyError, match="unknown parameter"):
        prob.power_curve([8.0], parameter="environment.no_such_thing")


def test_cut_in_and_rated_winds_of_the_points(tmp_path):
    """Cut-in: the lowest converged wind with positive power; rated: the lowest converged
    wind whose maximum tension reaches the bound (to ACTIVE_BOUND_RTOL). Failed points
    never count; a curve without a tension bound has no rated wind."""

    def pt(wind, power, tension, success=True):
        return CurvePoint(wind, "ok" if success else "failed", success, mean_power=power, max_tension=tension)

    points = [
        pt(4.0, -20.0, 400.0),
        pt(5.0, 50.0, 900.0, success=False),  # failed: its iterate's figures do not count
        pt(6.0, 80.0, 1500.0),
        pt(8.0, 900.0, 2999.0),  # within 1e-3 of 3 kN: active
        pt(10.0, 1500.0, 3000.0),
    ]
    assert cut_in_wind(points) == 6.0
    assert rated_wind(points, 3000.0) == 8.0
    assert rated_wind(points, 3100.0) is None  # never reached: no rated wind among them
    assert cut_in_wind(points[:1]) is None
    curve = PowerCurve("toy", WIND, points, points[0], tension_limit=3000.0)
    assert (curve.cut_in, curve.rated) == (6.0, 8.0)
    assert PowerCurve("toy", WIND, points, points[0]).rated is None
    files = curve.write(tmp_path, solutions=False)
    info = json.loads((tmp_path / "power_curve.json").read_text())
    assert (info["cut_in_wind"], info["rated_wind"], info["tension_limit"]) == (6.0, 8.0, 3000.0)
    assert tmp_path / "power_curve.png" in files


def test_tension_bound_of_a_problem():
    assert tension_bound(lk.load_problem("kite_flex/crosswind_pumping")) == pytest.approx(3000.0)


def test_a_converged_point_that_fails_its_checks_is_not_a_plain_success(tmp_path):
    """A point whose solver converged but whose solution fails a physical check (e.g. the
    grid does not resolve it) keeps ``success`` (the solver's verdict) and names the check
    in the ``checks`` column of the CSV and JSON; ``failed_checks`` lists it, so the
    command line keeps the folder as failed."""
    bad = "interval re-simulation mismatch 1.20e-01 > 0.001"
    points = [
        CurvePoint(8.0, "Solve_Succeeded", True, mean_power=900.0, max_tension=2000.0),
        CurvePoint(9.0, "Solve_Succeeded", True, mean_power=1000.0, max_tension=2100.0, checks=bad),
    ]
    curve = PowerCurve("toy", WIND, points, points[0], tension_limit=3000.0)
    assert curve.failed_checks == [points[1]]
    assert len(curve.converged) == 2
    curve.write(tmp_path, solutions=False)
    rows = (tmp_path / "power_curve.csv").read_text().splitlines()
    assert rows[0].split(",")[-1] == "checks" and rows[2].endswith(bad)
    info = json.loads((tmp_path / "power_curve.json").read_text())
    assert [p["checks"] for p in info["points"]] == ["", bad]
