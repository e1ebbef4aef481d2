"""More bundled optimal-control problems solved from their cold starts.

``kite_acrobat/traction``: the two-line kite's periodic sweep of maximum mean downwind
pull. The default run solves it as its file declares (40 intervals, refined where the
re-integration misses 1e-4: to 52, ~20 s); a uniform 60-interval grid without
refinement runs under ``pytest -m slow``.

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
def traction_declared():
    prob = lk.load_problem(TRACTION)
    return prob, prob.solve()


def _check_traction(prob, sol):
    assert sol.success, sol.summary()
    _check_bounds_and_period(prob, sol)
    # the sweep reaches the prescribed mirror azimuth at half period (the interval
    # boundary nearest T/2: the grid may be non-uniform)
    i_half = sol.transcription.boundary_index(0.5)
    starts = np.concatenate([[0.0], np.cumsum(sol.transcription.fractions)])
    assert starts[i_half] == pytest.approx(0.5, abs=0.5 / sol.transcription.N)
    assert np.degrees(sol.nodes.X[i_half, 0, 0]) <= -34.0 + 1e-6
    # the optimum steers at the delta travel limit (+-12 deg), the active bound
    delta = np.degrees(sol.trajectory.signals["delta"])
    assert np.max(np.abs(delta)) == pytest.approx(12.0, abs=1e-4)
    # the cold start (LAKSA's 8 deg sinusoid at 0.3 rad/s) pulls ~41.8 N; the optimum
    # ~51.5 N, with a wider sweep (+-47.7 deg)
    cold = _cold_start_mean(prob, "line_pull", [-1.0, 0.0, 0.0])
    assert sol.objective > 1.15 * cold


def test_traction_converges_and_resimulates_within_1e4(traction_declared):
    prob, sol = traction_declared
    _check_traction(prob, sol)
    # refined from 40 intervals (1.9e-4) until every interval re-integrates within 1e-4
    # (measured 9.7e-5 on 52); the orbit is stable, so flying the optimal controls open
    # loop over the whole period stays as close
    assert sol.interval_error < 1e-4 and sol.resimulation_error < 1e-4, sol.summary()
    passes = sol.stats["refinement"]["passes"]
    assert passes[0]["intervals"] == 40 and passes[0]["interval_error"] > 1e-4
    # the refined solution is a converged one; the iteration counts of the warm-started
    # passes are the IPOPT path's, machine-dependent (6 and 2 against 47 for the cold
    # start on one machine; bench/ prints them), so they are not asserted
    assert sol.success and passes[-1]["status"] == sol.status, passes
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])


@pytest.mark.slow
def test_traction_on_a_uniform_fine_grid():
    prob = lk.load_problem(TRACTION)
    sol = prob.solve(intervals=60, refine=0)
    _check_traction(prob, sol)
    # 60 intervals: measured 1.4e-5 interval-wise, 2.1e-5 over the whole period
    assert sol.interval_error < 1e-4, sol.summary()
    assert sol.resimulation_error < 1e-4, sol.summary()
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective_60"], rel=expected["rel_tol"])
    # and the refined 52-interval optimum agrees with it (measured 1e-4 apart)
    assert expected["objective"] == pytest.approx(expected["objective_60"], rel=1e-3)
