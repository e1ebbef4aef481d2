"""KiteElastic optimal control: ``kite_elastic/train_2_pumping``, periodic reeling of
the ground tethers of the two-kite train for maximum mean ground-winch power.

The fast tests check the model's ground-winch outputs against their definition, that the
bundled problem loads with its declared limits and that its NLP builds on a small grid.
The slow test solves it from its cold start (the declared grid, refined until every
interval re-integrates within 1e-4).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.collocation import Transcription, guess_from_samples
from laksa_ocp.ocp.problem_setup import sampled_guess
from tests.conftest import assert_loop_closes, assert_ocp_bounds_hold

PUMPING = "kite_elastic/train_2_pumping"


@pytest.fixture(scope="module")
def problem():
    return lk.load_problem(PUMPING)


def test_ground_winch_power_is_ground_tension_times_reel_out_speed(problem):
    """``ground_winch_power`` = sum over the ground tethers of the tension of the lowest
    segment times d(natural length)/dt, in SI; ``ground_tension`` the sum of those
    tensions (checked at a state off the equilibrium with non-zero reel rates)."""
    m, p = problem.model, problem.p
    rng = np.random.default_rng(3)
    x = problem.initial_state() * (1 + 1e-4 * rng.standard_normal(m.n_states))
    u = np.asarray(problem.equilibrium_controls(), float).copy()
    rates = {1: 0.02, 2: -0.01, 3: 0.03, 4: 0.005}  # d(ratio)/dtau
    for j, r in rates.items():
        u[m.control_index(f"tether{j}_length_ratio_rate")] = r
    outs = m.output_function(0.0, x, u, p)
    od = {n: np.asarray(ca.DM(v)).ravel() for n, v in zip(m.output_names, outs, strict=True)}
    value = dict(zip(m.parameter_names, p, strict=True))
    L0 = value["reference.length"]
    tension, power = 0.0, 0.0
    for j in (1, 2):  # the two ground tethers
        L00 = value[f"tether_{j}.natural_length"]
        T = od[f"tether{j}_tensions"][0]
        tension += T
        power += T * rates[j] * L00 / L0
    assert od["ground_tension"][0] == pytest.approx(tension, rel=1e-12)
    assert power != 0.0
    assert od["ground_winch_power"][0] == pytest.approx(power, rel=1e-12)
    # in SI: units m_1 g of force and sqrt(g L0) of speed
    assert m.si_factor("power", p) == pytest.approx(m.si_factor("force", p) * m.si_factor("velocity", p))


def test_bundled_problem_declares_its_limits(problem):
    spec = problem.ocp.spec
    names = {(b.name, b.component) for b in spec.bounds}
    # every lumped segment of every tether bounded in tension, from below and above
    for j, segments in ((1, 6), (2, 6), (3, 3), (4, 3)):
        for c in range(segments):
            assert (f"tether{j}_tensions", c) in names
    tensions = [b for b in spec.bounds if b.name.endswith("_tensions")]
    assert all(b.lower > 0 and np.isfinite(b.upper) for b in tensions)
    # minimum altitude of every kite and every tether mass (z points down)
    heights = [n for n in problem.model.state_names if n.endswith("_z")]
    assert len(heights) == 2 + 14
    bounded = {b.name: b for b in spec.bounds}
    assert all(bounded[n].upper < 0 for n in heights)
    for k in (1, 2):
        assert f"kite{k}_alpha" in bounded and f"kite{k}_beta" in bounded
    for j in (1, 2, 3, 4):
        assert f"tether{j}_length_ratio" in bounded and f"tether{j}_length_ratio_rate" in bounded
    assert problem.ocp.expected["objective_lower"] < problem.ocp.expected["objective_upper"]


def test_nlp_builds_and_is_finite_at_the_cold_start(problem):
    """The transcription builds on a small grid; constraints and objective are finite at
    the cold start, and the cold start consumes power (symmetric yo-yo reeling without
    depower: the reel-out tension is lower than the reel-in tension)."""
    ocp = problem.ocp.with_grid(4, 3)
    sample, _ = sampled_guess(problem, ocp)
    tr = Transcription(problem.model, problem.p, ocp.spec)
    nx = problem.model.n_states + 8  # 108 states + length ratios and reel rates
    assert tr.nx == nx
    assert tr.n_w >= 4 * 4 * nx
    g = guess_from_samples(tr, ocp.horizon_guess_tau, sample)
    w = tr.pack(g)
    P = tr.parameters(0.0, 1.0, w)
    fg = ca.Function("fg", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["f"], tr.nlp["g"]])
    f, gg = (np.asarray(v).ravel() for v in fg(w, P))
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(gg))
    traj = problem.simulate(end=30.0, step=0.05)
    assert traj.status == "completed"
    window = traj.tau >= 20.0 - 1e-9
    mean_power = np.trapezoid(np.asarray(traj.signals["ground_winch_power"])[window], traj.tau[window]) / 10.0
    assert mean_power < 0.0


@pytest.mark.slow
def test_pumping_converges_from_its_cold_start(problem):
    sol = problem.solve()
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(problem, sol)
    assert_loop_closes(problem, sol)
    assert sol.interval_error <= 1e-4, sol.summary()
    exp = problem.ocp.expected
    assert exp["objective_lower"] <= sol.objective <= exp["objective_upper"], sol.summary()
