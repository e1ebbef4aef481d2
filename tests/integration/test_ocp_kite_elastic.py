"""KiteElastic optimal control: ``kite_elastic/train_2_upper_manoeuvre``, a periodic
manoeuvre of the upper kite of the two-kite train (flown by the lengths of its two
tethers) for maximum mean tension at the ground.

The fast tests check the model's winch outputs against their definition, the measurement
behind the choice of cycle (symmetric reeling of the ground tethers without depower
consumes power), that the bundled problem loads with its declared limits and that its NLP
builds on a small grid. The slow test (about 200 s of CPU) solves it from its cold start
and refines it.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.collocation import Transcription, guess_from_samples
from laksa_ocp.ocp.problem_setup import sampled_guess
from laksa_ocp.ocp.refine import integrated_guess, split_grid
from laksa_ocp.ocp.solve import MAX_INTERVAL_ERROR, node_trajectory
from tests.conftest import assert_loop_closes, assert_ocp_bounds_hold

MANOEUVRE = "kite_elastic/train_2_upper_manoeuvre"


@pytest.fixture(scope="module")
def problem():
    return lk.load_problem(MANOEUVRE)


def test_winch_powers_are_tension_times_reel_out_speed(problem):
    """``ground_winch_power`` = sum over the ground tethers of the tension of the lowest
    segment times d(natural length)/dt, ``winch_power`` the same over every tether (each
    reeled at its lower end), ``ground_tension`` the sum of the ground tethers' lowest
    tensions (checked at the equilibrium state with non-zero reel rates: a perturbation of
    1e-4 of the positions would slacken the stiff segments)."""
    m, p = problem.model, problem.p
    x = problem.initial_state()
    u = np.asarray(problem.equilibrium_controls(), float).copy()
    rates = {1: 0.002, 2: -0.001, 3: 0.003, 4: 0.0005}  # d(ratio)/dtau, slow: the lines stay taut
    for j, r in rates.items():
        u[m.control_index(f"tether{j}_length_ratio_rate")] = r
    outs = m.output_function(0.0, x, u, p)
    od = {n: np.asarray(ca.DM(v)).ravel() for n, v in zip(m.output_names, outs, strict=True)}
    value = dict(zip(m.parameter_names, p, strict=True))
    L0 = value["reference.length"]
    tension, power, total = 0.0, 0.0, 0.0
    for j in (1, 2, 3, 4):  # tethers 1 and 2 from the ground, 3 and 4 from kite 1
        L00 = value[f"tether_{j}.natural_length"]
        T = od[f"tether{j}_tensions"][0]
        total += T * rates[j] * L00 / L0
        if j <= 2:
            tension += T
            power += T * rates[j] * L00 / L0
    assert od["ground_tension"][0] == pytest.approx(tension, rel=1e-12)
    assert power != 0.0 and total != power
    assert all(od[f"tether{j}_tensions"][0] > 0 for j in (1, 2, 3, 4))
    assert od["ground_winch_power"][0] == pytest.approx(power, rel=1e-12)
    assert od["winch_power"][0] == pytest.approx(total, rel=1e-12)
    # in SI: units m_1 g of force and sqrt(g L0) of speed
    assert m.si_factor("power", p) == pytest.approx(m.si_factor("force", p) * m.si_factor("velocity", p))


def test_symmetric_ground_reeling_without_depower_consumes_power(tmp_path):
    """The measurement behind the choice of cycle: train_2's deflections do not enter the
    dynamics (zero control derivatives), so nothing depowers the kites, and reeling both
    ground tethers out and in (1 + 0.03 sin(omega t), 31.9 s) takes more work on
    reel-in than it gives on reel-out: the mean ground-winch power over the third period
    is negative (the reel-in tension exceeds the reel-out tension)."""
    file = tmp_path / "reeling.toml"
    signal = (
        '{ shape = "sinusoid", amplitude = 0.03, omega = { value = 0.19679, unit = "rad/s" }, offset = 1.0 }'
    )
    file.write_text(
        'extends = "kite_elastic/train_2"\n'
        '[control]\nlaw = "open_loop"\n[control.signals]\n'
        f"tether1_length_ratio = {signal}\ntether2_length_ratio = {signal}\n"
    )
    prob = lk.load_problem(file)
    m, x = prob.model, prob.initial_state()
    y, u, p = ca.SX.sym("y", m.n_states), ca.SX.sym("u", m.n_controls), ca.SX.sym("p", m.n_parameters)
    du = ca.Function("du", [y, u, p], [ca.jacobian(m.ode(0, y, u, p), u)])
    J = np.asarray(du(x, prob.equilibrium_controls(), prob.p))
    for k in (1, 2):
        for c in "are":
            assert np.all(J[:, m.control_index(f"kite{k}_delta_{c}")] == 0.0)
    traj = prob.simulate(end=30.0, step=0.05)
    assert traj.status == "completed"
    window = traj.tau >= 20.0 - 1e-9
    power = np.asarray(traj.signals["ground_winch_power"]).ravel()[window]
    mean_power = np.trapezoid(power, traj.tau[window]) / 10.0
    assert mean_power < 0.0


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
    for j in (3, 4):  # the upper tethers are the decisions
        assert f"tether{j}_length_ratio" in bounded and f"tether{j}_length_ratio_rate" in bounded
    assert problem.ocp.expected["objective_lower"] < problem.ocp.expected["objective_upper"]


def test_nlp_builds_and_is_finite_at_the_cold_start(problem):
    """The transcription builds on a small grid; constraints and objective are finite at
    the cold start."""
    ocp = problem.ocp.with_grid(4, 3)
    sample, _ = sampled_guess(problem, ocp)
    tr = Transcription(problem.model, problem.p, ocp.spec)
    assert tr.nx >= problem.model.n_states + 4  # + the upper length ratios and reel rates
    assert tr.n_w >= 4 * 4 * tr.nx
    g = guess_from_samples(tr, ocp.horizon_guess_tau, sample)
    w = tr.pack(g)
    P = tr.parameters(0.0, 1.0, w)
    fg = ca.Function("fg", [tr.nlp["x"], tr.nlp["p"]], [tr.nlp["f"], tr.nlp["g"]])
    f, gg = (np.asarray(v).ravel() for v in fg(w, P))
    assert np.all(np.isfinite(f)) and np.all(np.isfinite(gg))


@pytest.mark.slow
def test_refined_manoeuvre_from_its_cold_start():
    """The declared solve from the cold start and its refinement pass (the file's
    settings): the refined orbit converges within the file's band, holds every declared
    bound and closes; its collocation polynomials describe a trajectory of the model (the
    interval re-integration below MAX_INTERVAL_ERROR, which the declared grid's is not:
    the solution is ``good``), and that trajectory, flown by CVODES from every node, keeps
    every lumped segment taut between the collocation points too (the bounds hold at the
    points only). The aim of 1e-4 is not asserted: one pass does not reach it (see the
    problem file)."""
    prob = lk.load_problem(MANOEUVRE)
    sol = prob.solve()
    assert sol.success, sol.summary()
    declared, *passes = sol.stats["refinement"]["passes"]
    assert declared["intervals"] == 20 and declared["status"] == "Solve_Succeeded"
    assert passes and sol.transcription.N > 20, sol.stats["refinement"]
    expected = prob.ocp.expected
    assert expected["objective_lower"] <= sol.objective <= expected["objective_upper"]
    assert sol.interval_errors.max() < MAX_INTERVAL_ERROR, sol.stats["refinement"]
    assert sol.good, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    assert_loop_closes(prob, sol)
    tr = sol.transcription
    grid = split_grid(tr.fractions, np.full(tr.N, 3))
    fine = tr.on_grid(replace(tr.spec.collocation, intervals=len(grid.fractions), grid=tuple(grid.fractions)))
    flown = node_trajectory(fine, integrated_guess(tr, sol.nodes, fine, grid))
    for j in (1, 2, 3, 4):
        assert np.min(flown.signals[f"tether{j}_tensions"]) > 0.0, j


def test_the_train_is_rebuilt_with_the_gust_wind_for_a_flight(problem):
    """A flight under another wind rebuilds the model from its build options alone (the
    KiteElastic model also records its topology, which its builder does not take): same
    states, the wind changed, and the gust changes the dynamics."""
    from laksa_ocp.ocp.flight import plant_model

    m = problem.model
    sheared = plant_model(m, "shear_gust")
    assert sheared.options["wind"] == "shear_gust" and m.options["wind"] == "uniform"
    assert sheared.state_names == m.state_names and sheared.options["n_kites"] == 2
    x, u = problem.initial_state(), problem.equilibrium_controls()
    calm = np.asarray(m.ode(3.0, x, u, problem.p)).ravel()
    gusty = np.asarray(sheared.ode(3.0, x, u, problem.p)).ravel()
    assert np.all(np.isfinite(gusty)) and np.max(np.abs(gusty - calm)) > 0.0


@pytest.mark.slow
def test_tvlqr_of_the_declared_optimum_without_the_hamiltonian_memory():
    """The periodic TV-LQR of the 112-state orbit (declared grid, no refinement): the
    Hamiltonian method's transitions would hold gigabytes (80 intervals: over 10 GB), so
    ``auto`` takes the discrete method; its periodic Riccati solution converges and the
    sampled closed loop is stable (the open-loop orbit is not: one multiplier 1.7). The
    flight of these gains is not asserted: applied continuously under the sheared, gusty
    wind it diverges (see the model card)."""
    from laksa_ocp.ocp.reference import OptimalOrbit
    from laksa_ocp.ocp.tvlqr import HAMILTONIAN_MEMORY_LIMIT, LqrOptions, hamiltonian_bytes, periodic_lqr

    prob = lk.load_problem(MANOEUVRE)
    sol = prob.solve(refine=0)
    assert sol.success, sol.summary()
    orbit = OptimalOrbit.from_solution(sol)
    n = len(orbit.flown_indices)
    assert n == 112 and hamiltonian_bytes(len(orbit.starts), n, LqrOptions()) > HAMILTONIAN_MEMORY_LIMIT
    gains = periodic_lqr(orbit)
    assert gains.method == "discrete" and gains.converged
    assert np.max(np.abs(gains.discrete_multipliers)) < 1.0
