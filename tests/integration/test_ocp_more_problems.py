"""More bundled optimal-control problems solved from their cold starts.

``kite_acrobat/traction``: the two-line kite's periodic sweep of maximum mean downwind
pull. The default run solves it on a coarser grid than its file declares (30 instead of
60 intervals, ~20 s); the declared grid, with the regression value, runs under
``pytest -m slow``.

Each solve must converge with MUMPS, satisfy every declared bound at the collocation
points, close its period, agree with a CVODES re-integration interval by interval, and
beat the cold start it was started from.
"""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from tests.conftest import assert_ocp_bounds_hold

TRACTION = "kite_acrobat/traction"


def _check_bounds_and_period(prob, sol):
    assert_ocp_bounds_hold(prob, sol)
    X0, XN = sol.nodes.X[0, :, 0], sol.nodes.XN
    assert np.max(np.abs(X0 - XN)) < 1e-8


def _cold_start_mean(prob, output: str, projection) -> float:
    """Mean of an output (projected) over the cold start's guess window, from the law
    flown by CVODES: the value the optimum must beat."""
    setup = prob.ocp
    start, T = setup.guess.start_tau, setup.horizon_guess_tau
    traj = prob.simulate(end=start + T, step=T / 400)
    assert traj.status == "completed"
    window = traj.tau >= start - 1e-9
    values = np.asarray(traj.signals[output])[window] @ np.asarray(projection)
    return float(np.trapezoid(values, traj.tau[window]) / T)


@pytest.fixture(scope="module")
def traction_coarse():
    prob = lk.load_problem(TRACTION)
    return prob, prob.solve(intervals=30)


def _check_traction(prob, sol):
    assert sol.success, sol.summary()
    _check_bounds_and_period(prob, sol)
    # the sweep reaches the prescribed mirror azimuth at half period
    i_half = sol.nodes.X.shape[0] // 2
    assert np.degrees(sol.nodes.X[i_half, 0, 0]) <= -34.0 + 1e-6
    # the optimum steers at the delta travel limit (+-12 deg), the active bound
    delta = np.degrees(sol.trajectory.signals["delta"])
    assert np.max(np.abs(delta)) == pytest.approx(12.0, abs=1e-4)
    # the cold start (LAKSA's 8 deg sinusoid at 0.3 rad/s) pulls ~41.8 N; the optimum
    # ~51.5 N, with a wider sweep (+-47.7 deg)
    cold = _cold_start_mean(prob, "line_pull", [-1.0, 0.0, 0.0])
    assert sol.objective > 1.15 * cold


def test_traction_converges_on_a_coarse_grid(traction_coarse):
    prob, sol = traction_coarse
    _check_traction(prob, sol)
    # 30 cubic Radau intervals over 20.9 s: interval-wise re-integration within 1e-3 of
    # each quantity's scale (measured 7.8e-4; the declared 60 intervals give 1.4e-5)
    assert sol.interval_error < 1e-3, sol.summary()
    # grid convergence: the 30-interval optimum (51.458 N) is within 5e-5 of the
    # 60-interval one (measured), well inside the file's regression tolerance
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])


@pytest.mark.slow
def test_traction_on_its_declared_grid():
    prob = lk.load_problem(TRACTION)
    sol = prob.solve()
    _check_traction(prob, sol)
    # 60 intervals: measured 1.4e-5 interval-wise; the orbit is stable, so flying the
    # optimal controls open loop over the whole period stays as close (measured 2.1e-5)
    assert sol.interval_error < 1e-4, sol.summary()
    assert sol.resimulation_error < 1e-4, sol.summary()
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])
