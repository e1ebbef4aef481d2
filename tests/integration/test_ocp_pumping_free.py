"""The free-period pumping cycle (``kite_flex/pumping_cycle_free``): the fixed-period
problem with its horizon freed through ``extends``, solved from the same cold start."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from tests.conftest import assert_ocp_bounds_hold

FREE, FIXED = "kite_flex/pumping_cycle_free", "kite_flex/pumping_cycle"


def test_free_pumping_is_the_fixed_problem_with_a_free_period():
    free, fixed = lk.load_problem(FREE), lk.load_problem(FIXED)
    a, b = free.ocp.spec, fixed.ocp.spec
    assert b.horizon.fixed is not None and a.horizon.fixed is None
    assert (a.horizon.lower, a.horizon.upper) == (20.0, 200.0)
    # the period starts at the fixed problem's (the cold start's) 6 tau
    assert a.horizon.guess == pytest.approx(b.horizon.fixed, rel=1e-12)
    assert a.homotopy.release_horizon and a.homotopy.warm_start
    assert a.homotopy.stages == b.homotopy.stages
    # everything else is inherited
    assert a.bounds == b.bounds and a.objective == b.objective
    assert a.collocation.intervals == 80 and b.collocation.intervals == 100  # declared
    assert a.free_controls == b.free_controls
    assert a.extra_derivatives == b.extra_derivatives and a.phase_fix == b.phase_fix


@pytest.fixture(scope="module")
def free_coarse():
    prob = lk.load_problem(FREE)
    return prob, prob.solve(intervals=40)


def test_free_period_optimum_is_interior_and_beats_the_fixed_period(free_coarse):
    prob, sol = free_coarse
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    h = prob.ocp.spec.horizon
    # an interior optimum: the period is set by the physics, not by its bounds
    assert h.lower + 1.0 < sol.period < h.upper - 1.0
    # the fixed 33 s cycle is feasible for the free problem, so the free optimum cannot
    # be worse than the fixed one's regression value (429.15 W at 100 intervals; at 40
    # intervals the grid changes the optimum by ~4e-3, far below the 27 % gained)
    fixed = lk.load_problem(FIXED).ocp.expected["objective"]
    assert sol.objective > 1.2 * fixed
    ex = prob.ocp.expected
    assert sol.objective == pytest.approx(ex["objective_40"], rel=ex["rel_tol"])
    assert sol.period == pytest.approx(ex["period_40"], rel=ex["rel_tol"])
    # a pumping cycle: reel out under high tension, in under low tension
    v, T = sol.trajectory.signals["reel_speed"], sol.trajectory.signals["tension_ground"]
    assert T[v > 0.5].mean() > 2.0 * T[v < -0.5].mean()
    assert np.ptp(sol.trajectory.signals["reel_out"]) == pytest.approx(120.0, rel=1e-6)


@pytest.mark.slow
def test_free_pumping_on_its_declared_grid():
    prob = lk.load_problem(FREE)
    sol = prob.solve()
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    ex = prob.ocp.expected
    assert sol.objective == pytest.approx(ex["objective"], rel=ex["rel_tol"])
    assert sol.period == pytest.approx(ex["period"], rel=ex["rel_tol"])
    # discretisation error of this grid at this long period (see the problem file)
    assert sol.interval_error < 1e-2, sol.summary()
