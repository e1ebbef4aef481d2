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
    assert a.collocation.intervals == 40 and b.collocation.intervals == 100  # declared
    assert a.refinement.passes == 4 and b.refinement.passes == 0
    assert a.free_controls == b.free_controls
    assert a.extra_derivatives == b.extra_derivatives and a.phase_fix == b.phase_fix


@pytest.fixture(scope="module")
def free_declared():
    prob = lk.load_problem(FREE)
    return prob, prob.solve()


@pytest.mark.slow  # the free-period solve (three starts) with its refinement: several min of CPU
def test_free_period_optimum_is_interior_and_beats_the_fixed_period(free_declared):
    prob, sol = free_declared
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    h = prob.ocp.spec.horizon
    # an interior optimum: the period is set by the physics, not by its bounds
    assert h.lower + 1.0 < sol.period < h.upper - 1.0
    # the fixed 33 s cycle is feasible for the free problem, so the free optimum cannot
    # be worse than the fixed one's regression value (429.15 W at 100 intervals; the
    # grids change the optimum by ~1e-3, far below the 27 % gained)
    fixed = lk.load_problem(FIXED).ocp.expected["objective"]
    assert sol.objective > 1.2 * fixed
    ex = prob.ocp.expected
    assert sol.objective == pytest.approx(ex["objective"], rel=ex["rel_tol"])
    assert sol.period == pytest.approx(ex["period"], rel=ex["rel_tol"])
    # a pumping cycle: reel out under high tension, in under low tension (time averages:
    # the refined grid's nodes are not evenly spaced)
    traj = sol.trajectory
    t_nodes = traj.tau * traj.time_scale
    t = np.linspace(0.0, t_nodes[-1], 4001)
    v, T = (np.interp(t, t_nodes, traj.signals[k]) for k in ("reel_speed", "tension_ground"))
    assert T[v > 0.5].mean() > 2.0 * T[v < -0.5].mean()
    assert np.ptp(sol.trajectory.signals["reel_out"]) == pytest.approx(120.0, rel=1e-6)


@pytest.mark.slow  # the free-period solve (three starts) with its refinement: several min of CPU
def test_free_pumping_refined_grid_resimulates_within_1e4(free_declared):
    prob, sol = free_declared
    # the done-means criterion, interval by interval and over the whole period
    assert sol.interval_error < 1e-4 and sol.resimulation_error < 1e-4, sol.summary()
    assert sol.interval_errors.max() == pytest.approx(sol.interval_error, rel=1e-12)
    info = sol.stats["refinement"]
    passes = info["passes"]
    # the declared 40-interval grid misses the tolerance, so the refinement had work to do;
    # how far it misses depends on the IPOPT path (2.4e-2 and 2.1e-3 on two machines of
    # one kind), so only the side of the tolerance is asserted
    assert passes[0]["intervals"] == 40 and passes[0]["interval_error"] > 1e-4
    assert info["stopped"] == "every interval within 0.0001"
    # the 40-interval optimum of the first pass is an intermediate figure of the IPOPT
    # path: which local optimum it lands on depends on the machine (544.1 W recorded as
    # objective_40, 503.9 W on a fresh clone of the unchanged code on another machine),
    # so only that it is a power-producing cycle is asserted
    assert passes[0]["objective"] > 0
    tr = sol.transcription
    # refined (more intervals than declared), within the refinement's own cap; how many
    # depends on the optimum's path (100 on one machine), so no count is asserted
    refinement = prob.ocp.spec.refinement
    assert tr.N == passes[-1]["intervals"] and 40 < tr.N <= refinement.max_intervals
    # refined where needed, not everywhere: the mismatch of the declared grid sits at the
    # reel-out/reel-in switches, orders of magnitude above that of the smooth phases, so
    # some intervals keep their 1/40 length; a split interval is at most half as long
    assert np.isclose(tr.fractions.max(), 1 / 40) and tr.fractions.min() <= 1 / 80 + 1e-15
    # the refined solution is a converged one; how many iterations the warm-started
    # passes take (and whether a warm start needs its homotopy fallback) is the IPOPT
    # path's, machine-dependent, so it is not asserted (bench/ prints it)
    assert sol.success and passes[-1]["status"] == sol.status, passes
