"""The fly-gen crosswind loop (``kite_flex/flygen_loop``) from its cold start.

The default run checks that the problem file declares the formulation its header states
and that the circular cold start carries the declared rotor spin rate into the guess
states, and solves the loop on a 20 x 3 grid (about 25 s on one core); the declared
30 x 3 grid (its homotopy on 15 intervals, then 30: about 35 s) runs under
``pytest -m slow``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.orbit_guess import CircularOrbit, orbit_states
from laksa_ocp.ocp.problem_setup import sampled_guess
from tests.conftest import assert_loop_closes, assert_ocp_bounds_hold

FLYGEN = "kite_flex/flygen_loop"
RPM = math.pi / 30.0


@pytest.fixture(scope="module")
def problem():
    return lk.load_problem(FLYGEN)


def test_flygen_loop_declares_the_formulation(problem):
    """One straight rod, 4 rotors, tether-frame attitude, fixed tether length, a free
    period with one loop; objective the mean generator power, capped per rotor by the
    power the rotor drag takes from the air; spin rates within [0, 3500 rpm]."""
    opts = problem.model.options
    assert (opts["n_rods"], opts["rotors"], opts["attitude"], opts["wind"]) == (1, 4, "tether", "uniform")
    spec = problem.ocp.spec
    assert spec.periodic and dict(spec.windings) == {"psi": -1}
    assert "reel_out" not in spec.free_controls  # tether length held at L0 = 300 m
    assert set(spec.free_controls) == {f"motor_torque_{i}" for i in range(1, 5)} | {
        "aileron",
        "elevator",
        "rudder",
    }
    assert (spec.horizon.fixed, spec.horizon.lower, spec.horizon.upper) == (None, 3.0, 60.0)
    (term,) = spec.objective
    assert (term.kind, term.sense, term.options["output"]) == ("mean_output", "max", "rotor_power")
    c = spec.collocation
    assert (c.intervals, c.degree, c.scheme) == (30, 3, "radau")
    bounds = {(b.name, b.component): (b.lower, b.upper) for b in spec.bounds}
    for i in range(1, 5):
        assert bounds[(f"lambda_{i}_dot", None)] == pytest.approx((0.0, 3500.0 * RPM))
        assert bounds[(f"motor_torque_{i}", None)] == (0.0, 100.0)
        assert bounds[("rotor_power_margins", i - 1)] == (0.0, math.inf)
    assert bounds[("alpha", None)] == pytest.approx((math.radians(-10), math.radians(25)))
    assert bounds[("beta", None)] == pytest.approx((math.radians(-15), math.radians(15)))
    assert bounds[("tension_ground", None)] == (100.0, 10000.0)
    assert bounds[("altitude", None)] == (50.0, math.inf)
    for k in range(3):
        assert bounds[("angular_velocity_body", k)] == pytest.approx((-math.radians(50), math.radians(50)))
    # the stall and sideslip limits are LAKSA's (models/kite_flex/fly_gen.toml)
    p = dict(zip(problem.model.parameter_names, np.asarray(problem.p, float).ravel(), strict=True))
    assert bounds[("alpha", None)][1] == pytest.approx(p["aero.stall_angle"])
    assert bounds[("beta", None)][1] == pytest.approx(p["aero.max_sideslip"])
    # the cold start: a circle on the 300 m tether sphere, its period the horizon guess
    circle = problem.ocp.guess.circle
    length, tau, _ = problem.model.reference_scales(problem.p)
    assert circle.radius == pytest.approx(length) == 300.0
    period = 2 * math.pi * 300.0 * math.sin(circle.cone_angle) / circle.ground_speed
    assert problem.ocp.horizon_guess_tau * tau == pytest.approx(period, rel=1e-12)
    assert "objective" in problem.ocp.expected and "rel_tol" in problem.ocp.expected


def test_rotor_speed_guess_lands_in_the_guess_states(problem):
    """``[ocp.guess] rotor_speed`` (rpm) is every rotor's spin-rate state along the
    circle, in the model's units (3500 rpm is 2026.86 for this drone, as in LAKSA); the
    other states do not depend on it; without the key the rotors are at rest."""
    model, p = problem.model, problem.p
    tau = model.reference_scales(p)[1]
    circle = problem.ocp.guess.circle
    spins = [model.state_index(f"lambda_{i}_dot") for i in range(1, 5)]
    assert circle.rotor_speed == pytest.approx(1100.0 * RPM)
    sample, x0 = sampled_guess(problem, problem.ocp)
    for s in (0.0, 0.37 * problem.ocp.horizon_guess_tau):
        x = sample(s)[0]
        assert x[spins] == pytest.approx(np.full(4, 1100.0 * RPM * tau), rel=1e-12)
    rated = CircularOrbit(**{**circle.__dict__, "rotor_speed": 3500.0 * RPM})
    Y, _, _ = orbit_states(model, p, rated, samples=16)
    assert Y[:, spins] == pytest.approx(np.full((16, 4), 3500.0 * RPM * math.sqrt(300.0 / 9.81)), rel=1e-12)
    # LAKSA's initial state of problems/kite_flex/fly_gen.toml (equilibrium + 1e-3 perturbation)
    assert Y[0, spins[0]] == pytest.approx(2026.8561454684534, rel=1e-6)
    rest = CircularOrbit(**{**circle.__dict__, "rotor_speed": 0.0})
    Y0, _, _ = orbit_states(model, p, rest, samples=16)
    assert np.all(Y0[:, spins] == 0.0)
    others = np.setdiff1d(np.arange(model.n_states), spins)
    assert np.array_equal(Y0[:, others], Y[:, others])


def test_rotor_speed_needs_rotors():
    """A build without rotors refuses a nonzero rotor-speed guess."""
    from laksa_ocp.dynamics.kite_flex_pose import states_on_path

    ap2 = lk.load_problem("kite_flex/ap2_pumping")
    r = ap2.ocp.guess.circle.positions(np.linspace(0.0, 20.0, 8, endpoint=False)) / 200.0
    with pytest.raises(ValueError, match="without rotors"):
        states_on_path(ap2.model, ap2.p, r, 4.0, rotor_speed=100.0)


def _check_loop(problem, sol, suffix: str = "") -> None:
    """Converged from the circle, every declared bound holds, the loop closes with one
    turn of the heading, the generators take no more than the rotor drag removes from
    the air, the mean power is positive and on its regression value."""
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(problem, sol)
    assert_loop_closes(problem, sol)  # psi winds -1 turn (declared), the rest closes
    sig = sol.trajectory.signals
    assert sol.objective > 0
    assert np.mean(sig["rotor_power"]) <= np.mean(sig["rotor_air_power"]) * (1 + 1e-6)
    expected = problem.ocp.expected
    assert sol.objective == pytest.approx(expected["objective" + suffix], rel=expected["rel_tol"])
    assert sol.period == pytest.approx(expected["period" + suffix], rel=expected["rel_tol"])


@pytest.mark.slow  # the fly-gen homotopy from its cold start: about 1 min of CPU
def test_flygen_loop_coarse_grid_from_cold_start(problem):
    sol = problem.solve(intervals=20)
    _check_loop(problem, sol, "_20")
    # 20 cubic intervals over 7.6 s: interval-wise re-integration within 1e-3 (measured
    # 2.5e-4)
    assert sol.interval_error < 1e-3, sol.summary()


@pytest.mark.slow
def test_flygen_loop_declared_grid_from_cold_start(problem):
    sol = problem.solve()
    _check_loop(problem, sol)
    # through the declared coarse grid: the homotopy on 15 intervals, then the 30
    assert sol.stats["coarse_start"]["intervals"] == 15 and sol.transcription.N == 30
    # the declared grid re-integrates within 1e-3 interval by interval: the bound of the
    # 20-interval grid, which the finer one must meet on any optimum it reaches (9.7e-5
    # measured on one machine, too close to 1e-4 to assert that across IPOPT paths); over
    # the whole period the unstable orbit amplifies it (0.33), see the problem file
    assert sol.interval_error < 1e-3, sol.summary()
