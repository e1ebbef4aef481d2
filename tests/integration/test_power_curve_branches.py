"""Power curves: the first point is ``optimize``'s optimum, continuation branches each
from its own start, serially and on a 2-worker Dask LocalCluster (point-mass traction
loop, 20 intervals: a solve takes about a second)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.ocp.power_curve import power_curve, tension_at_bound
from laksa_ocp.ocp.power_curve_branches import Branch, branched_power_curve, split_branches
from laksa_ocp.parallel import dask_available
from tests.conftest import TRACTION_LOOP_ONE_START

PROBLEM = TRACTION_LOOP_ONE_START
WINDS = [9.0, 10.0, 11.0]
#: the figures compared between two runs of the same start and steps
FIGURES = ("wind", "status", "success", "mean_power", "period", "max_tension", "iterations")


@pytest.fixture(scope="module")
def serial():
    return power_curve(lk.load_problem(PROBLEM), WINDS)


def _figures(curve):
    return [tuple(getattr(pt, k) for k in FIGURES) for pt in curve.points]


def test_first_point_is_the_optimize_optimum(serial):
    """The first point is the problem solved by Problem.solve's declared path (the same
    NLP and IPOPT run, so the same numbers); its re-solve on the parametric NLP, warm
    from its nodes and multipliers, converges back to it (IPOPT tol 1e-8 on the scaled
    problem: 1e-6 relative on the mean power leaves room for the barrier's last step)."""
    declared = lk.load_problem(PROBLEM).solve()
    first = next(pt for pt in serial.points if pt.wind == 10.0)
    assert first is serial.start and first.success
    assert first.solution.objective == declared.objective and first.period == declared.period
    assert serial.resolve is not None and serial.resolve.success
    assert serial.resolve.solution.objective == pytest.approx(declared.objective, rel=1e-6)
    assert all(pt.success for pt in serial.points), [pt.status for pt in serial.points]


def test_split_branches():
    assert split_branches([4, 5, 6], 5.0, 1) == [Branch(5.0, (4.0, 5.0, 6.0))]
    assert split_branches([4, 5, 6], 5.0, 2) == [Branch(5.0, (4.0, 5.0)), Branch(5.0, (6.0,))]
    # all above the design wind: one branch, a second one split off with its own anchor
    assert split_branches([11, 12, 13, 14], 10.0, 2) == [
        Branch(10.0, (11.0, 12.0)),
        Branch(13.0, (13.0, 14.0)),
    ]
    # three branches: the longest (4..10 below the design wind 10) split, its far half
    # anchored at its wind nearest the design wind
    winds = list(np.arange(4.0, 17.0))
    got = split_branches(winds, 10.0, 3)
    assert got == [
        Branch(6.0, (4.0, 5.0, 6.0)),
        Branch(10.0, (7.0, 8.0, 9.0, 10.0)),
        Branch(10.0, (11.0, 12.0, 13.0, 14.0, 15.0, 16.0)),
    ]
    assert sorted(w for b in got for w in b.winds) == winds
    assert split_branches([4.0], 10.0, 4) == [Branch(10.0, (4.0,))]


def test_two_branches_in_this_process_give_the_serial_numbers(serial):
    """Both branches start at the problem's own wind (one walks down, one up), as the
    serial curve's two walks do: the same NLP, starts and steps, so the same numbers."""
    curve, results = branched_power_curve(PROBLEM, WINDS, branches=2)
    assert [r.branch for r in results] == [Branch(10.0, (9.0, 10.0)), Branch(10.0, (11.0,))]
    assert _figures(curve) == _figures(serial)


@pytest.mark.skipif(not dask_available(), reason='needs Dask: pip install "laksa-ocp[distributed]"')
def test_two_branches_on_a_two_worker_local_cluster(serial, tmp_path):
    """The command on a 2-worker LocalCluster: the serial numbers, each point's solution
    sent back and written where the serial command writes it."""
    out = tmp_path / "curve"
    args = ["power-curve", PROBLEM, "--wind", "9:11:1", "--workers", "2", "--out", str(out), "--no-plots"]
    assert main(args) == 0
    with (out / "power_curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r["wind [m/s]"]) for r in rows] == WINDS
    for r, pt in zip(rows, serial.points, strict=True):
        assert r["success"] == "True"
        assert float(r["mean_power [W]"]) == pt.mean_power  # written with repr: exact
        assert int(r["iterations"]) == pt.iterations
        folder = out / "points" / f"wind_{pt.wind:06.2f}"
        assert (folder / "nodes.npz").is_file() and (folder / "point.json").is_file()
    info = json.loads((out / "power_curve.json").read_text())
    assert info["start"]["mean_power"] == serial.start.mean_power


def test_secant_predictor_extrapolates_every_node():
    """The secant guess is the straight line through the last two converged points,
    continued by the next step over the last one (exact in floating point for these
    dyadic values)."""
    from laksa_ocp.ocp.layout import Guess
    from laksa_ocp.ocp.power_curve import secant_guess

    before = Guess(X=np.zeros((2, 3, 4)), XN=np.zeros(3), V=np.zeros((2, 1)), T=1.0)
    last = Guess(X=np.ones((2, 3, 4)), XN=np.full(3, 2.0), V=np.full((2, 1), -1.0), T=1.5)
    got = secant_guess(before, last, 0.5)
    np.testing.assert_array_equal(got.X, np.full((2, 3, 4), 1.5))
    np.testing.assert_array_equal(got.XN, np.full(3, 3.0))
    np.testing.assert_array_equal(got.V, np.full((2, 1), -1.5))
    assert got.T == 1.75
    with pytest.raises(ValueError, match="unknown predictor"):
        power_curve(lk.load_problem(PROBLEM), WINDS, predictor="tangent")


def _expected(prob, key: str) -> tuple[float, float]:
    band = prob.ocp.expected
    return float(band[key]), float(band["rel_tol"])


@pytest.mark.slow
def test_ap2_curve_above_the_design_wind_on_the_declared_grid():
    """AP2 on its declared 40 x 4 grid (refine 0; about 70 s of CPU): the 10 m/s start is
    optimize's optimum, inside the problem's [ocp.expected] band (the measured spread of
    its local optima); at 10 and 11 m/s the 1800 N tension bound is active (the rated
    region: the optimum at 10 m/s already pulls at the cap), and the power still rises
    with the wind by more than the 2.9 % spread of the local optima (a cycle tension
    capped gains reel speed with the wind: measured +11.5 %)."""
    prob = lk.load_problem("kite_flex/ap2_pumping")
    curve = power_curve(prob, [10.0, 11.0], refine=0)
    assert [pt.success for pt in curve.points] == [True, True], [pt.status for pt in curve.points]
    at10, at11 = curve.points
    value, tol = _expected(prob, "objective")
    assert at10 is curve.start and at10.mean_power == pytest.approx(value, rel=tol)
    assert curve.tension_limit == 1800.0
    assert all(tension_at_bound(pt, curve.tension_limit) for pt in curve.points)
    assert at11.mean_power > 1.029 * at10.mean_power
    assert curve.rated == 10.0 and curve.cut_in == 10.0


@pytest.mark.slow
def test_crosswind_curve_first_point_takes_the_declared_path():
    """The crosswind cycle's first point follows optimize's declared path (the coarse
    15-interval homotopy, then the 30 x 3 grid; refine 0, about 80 s of CPU): converged,
    inside the problem's band for the declared grid."""
    prob = lk.load_problem("kite_flex/crosswind_pumping")
    curve = power_curve(prob, [15.0], refine=0)
    (pt,) = curve.points
    assert pt.success, pt.status
    value, tol = _expected(prob, "objective_declared")
    assert pt.mean_power == pytest.approx(value, rel=tol)
    assert curve.resolve is not None and curve.resolve.success
