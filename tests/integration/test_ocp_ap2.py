"""The Ampyx AP2 pumping-cycle benchmark (``kite_flex/ap2_pumping``) from its cold start.

The declared solve (one cold start, the homotopy on 20 intervals of degree 4 then the
40 intervals warm-started; the state grid refined with the 40 decisions held: minutes
of CPU) runs under ``pytest -m slow``. The problem has many local optima and which one
a start reaches depends on round-off (1e-12 perturbations of the start ended at
4685-4826 W on one machine), so the regression band is the measured spread of the
optima (the problem file's header). The
default run checks the pieces it is built from (the circular cold start, the
tether-frame attitude: ``test_kite_flex_attitude.py``) and that the problem file reads
into the benchmark's OCP.
"""

from __future__ import annotations

import math

import pytest

import laksa_ocp as lk
from tests.conftest import assert_loop_closes, assert_ocp_bounds_hold

AP2 = "kite_flex/ap2_pumping"


def test_ap2_problem_declares_the_benchmark():
    """The file's OCP is the fact sheet's: free period in [20, 70] s, one loop (the
    heading winds once), reel speed zero at t = 0, 40 x 4 Radau, the bounds of 5.2-5.3."""
    prob = lk.load_problem(AP2)
    spec = prob.ocp.spec
    assert (spec.horizon.lower, spec.horizon.upper) == (20.0, 70.0)
    assert dict(spec.windings) == {"psi": -1}
    assert spec.phase_fix == ("reel_out_rate", 0.0)
    c = spec.collocation
    assert (c.intervals, c.degree, c.scheme) == (40, 4, "radau")
    assert spec.homotopy.coarse_intervals == 20 and spec.homotopy.coarse_degree == 2
    assert prob.ocp.multistart.plan() == [(1.6, None)]  # one start, the circle sampled over 34.69 s
    bounds = {(b.name, b.component): (b.lower, b.upper) for b in spec.bounds}
    assert bounds[("tension_ground", None)] == (50.0, 1800.0)
    assert bounds[("airspeed", None)] == (10.0, 32.0)
    assert bounds[("alpha", None)] == pytest.approx((math.radians(-6), math.radians(9)))
    assert bounds[("beta", None)] == pytest.approx((math.radians(-20), math.radians(20)))
    assert bounds[("tether_axis_cosine", None)][0] == pytest.approx(math.cos(math.radians(40)))
    for k in range(3):
        assert bounds[("angular_velocity_body", k)] == pytest.approx((-math.radians(50), math.radians(50)))
    assert bounds[("reel_out", None)] == (-190.0, 500.0)  # tether 10 ... 700 m about 200 m
    # the cold start's period is the circle's: 2 pi 200 sin 15 deg / 15 m/s = 21.68 s
    tau = prob.model.reference_scales(prob.p)[1]
    circle = 2 * math.pi * 200.0 * math.sin(math.radians(15.0)) / 15.0
    assert prob.ocp.horizon_guess_tau * tau == pytest.approx(circle, rel=1e-12)


@pytest.mark.slow
def test_ap2_pumping_from_its_cold_start_through_the_coarse_grid():
    """The declared solve from its one cold start (the circle sampled over 1.6 x 21.68 s):
    its 40 x 4 power is within 5 % of awebox's
    4794.29 W on the same grid or above it (the benchmark's criterion; the measured
    optima lie in 4653-5146 W) and within the file's band. Then the state
    grid is refined with the 40 piecewise-constant decisions held: every interval
    re-integrates within 1e-4, every declared bound holds and the period closes with
    one turn of the heading."""
    prob = lk.load_problem(AP2)
    sol = prob.solve()
    assert sol.success, sol.summary()
    expected = prob.ocp.expected
    declared, *passes = sol.stats["refinement"]["passes"]
    assert declared["intervals"] == 40 and declared["status"] == "Solve_Succeeded"
    assert declared["objective"] >= 0.95 * 4794.29
    assert declared["objective"] == pytest.approx(expected["objective"], rel=expected["rel_tol"])
    # the refined solution: the benchmark's 40 decisions, the dynamics resolved
    tr = sol.transcription
    assert tr.N > 40 and tr.control_of[-1] == 39
    assert sol.interval_errors.max() <= 1e-4, sol.stats["refinement"]
    assert sol.stats["refinement"]["stopped"].startswith("every interval within")
    assert_ocp_bounds_hold(prob, sol)
    assert_loop_closes(prob, sol)  # psi winds -1 turn (declared), the rest closes
    assert sol.objective >= 0.95 * 4794.29
    assert sol.objective == pytest.approx(expected["objective_refined"], rel=expected["rel_tol"])
    # the refined solution is the last pass's; an earlier pass is a step of the path (measured
    # here: a first pass on 151 intervals ended after 799 iterations without Solve_Succeeded,
    # the next, on 157 intervals, converged in 79)
    assert passes and passes[-1]["status"] == "Solve_Succeeded", passes
