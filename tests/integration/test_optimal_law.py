"""Flying an optimal-control solution: replay, TV-LQR, Floquet multipliers, robustness.

One coarse solve of ``kite_surf/optimal_steering`` (16 intervals) serves the module.
KiteSurf's optimal orbit has an unstable lateral mode (Floquet exponent about 1.3 per
tau, so one period of 4 pi tau multiplies a deviation by ~1e7): replayed open loop it
drifts away within one period; the periodic TV-LQR must make it stable.
"""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.laws import LawContext
from laksa_ocp.ocp import load_solution, resimulate
from laksa_ocp.ocp.flight import (
    FlightOptions,
    Flyer,
    open_loop_report,
    orbit_multipliers,
    relative_deviation,
    tracking_run,
)
from laksa_ocp.ocp.optimal_law import OptimalControlLaw, decision_limits
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.solve import state_scales
from laksa_ocp.ocp.tvlqr import LqrOptions, periodic_lqr
from laksa_ocp.system import System
from tests.toy_models import one_dof_model, push_orbit

#: monodromy tolerances: ample for multipliers of modulus >~ 1e-3 (closed loop) and for
#: the dominant open-loop multiplier
MONODROMY = FlightOptions(rtol=1e-7, atol=1e-9)
#: Riccati sweep stopped at 1e-4 relative periodicity of P(0): the gains are then
#: within ~1e-4 of the periodic solution, far below what stability depends on
LQR = LqrOptions(tol=1e-4, rtol=1e-6, atol=1e-8)


@pytest.fixture(scope="module")
def solved():
    prob = lk.load_problem("kite_surf/optimal_steering")
    sol = prob.solve(intervals=16)
    assert sol.success, sol.status
    return prob, sol


@pytest.fixture(scope="module")
def orbit(solved):
    return OptimalOrbit.from_solution(solved[1])


@pytest.fixture(scope="module")
def gains(orbit):
    g = periodic_lqr(orbit, LQR)
    assert g.converged, g.history
    return g


@pytest.fixture(scope="module")
def open_loop_multipliers(orbit):
    return orbit_multipliers(OptimalControlLaw(orbit), options=MONODROMY)


def test_law_reproduces_the_collocation_controls(orbit):
    """The law's controls at the nodes are the chain values the collocation used."""
    law = OptimalControlLaw(orbit)
    system = System(orbit.model, law)
    tr_nodes = orbit.starts[:, None] + orbit.lengths[:, None] * orbit.scheme.points[None, :]
    z = ca.SX.sym("z", len(orbit.chains.state_names))
    v = ca.SX.sym("v", len(orbit.chains.decision_names))
    u_of = ca.Function("u", [z, v], [orbit.chains.controls(z, v)])
    worst = 0.0
    for k in range(tr_nodes.shape[0]):
        for j in range(1, tr_nodes.shape[1]):  # interior points: away from the jumps
            x = orbit.nodes.X[k, :, j]
            u_law = np.asarray(system.controls(tr_nodes[k, j], x[orbit.flown_indices], orbit.p)).ravel()
            u_col = np.asarray(u_of(x[orbit.ny :], orbit.nodes.V[k])).ravel()
            worst = max(worst, float(np.max(np.abs(u_law - u_col))))
    assert worst < 1e-13  # same arithmetic, round-off only
    assert law.period(orbit.model, orbit.p) == pytest.approx(orbit.period)
    b = law.breakpoints(orbit.model, orbit.p, 0.0, 2 * orbit.period)
    assert len(b) == 2 * len(orbit.starts) - 1  # every interval start but tau = 0


def test_saved_solution_gives_the_same_law(solved, orbit, tmp_path):
    prob, sol = solved
    sol.save(tmp_path / "sol")
    other = OptimalOrbit.from_saved(load_solution(tmp_path / "sol"), prob)
    assert other.flown_names == orbit.flown_names
    for tau in (0.0, 0.37, 5.1, orbit.period - 1e-3, 3 * orbit.period + 1.0):
        assert np.array_equal(other.x(tau), orbit.x(tau))
        assert np.array_equal(other.v(tau), orbit.v(tau))


def test_open_loop_replay_matches_collocation_to_discretisation_accuracy(solved, orbit):
    """Each interval flown by the law from its node ends where ``resimulate`` (the
    discretisation check of the solve) ends: both integrate the same ODE with the same
    controls at 1e-10 tolerances, so they agree to ~1e-8 (tolerance 1e-6); the mismatch
    to the next node is then the collocation's own discretisation error."""
    prob, sol = solved
    tr = sol.transcription
    err_resim, ends = resimulate(tr, sol.nodes, restart=True)
    flyer = Flyer(System(orbit.model, OptimalControlLaw(orbit)))
    # resimulate's own relative measure (scales from the interval-end nodes)
    scales = state_scales(tr, orbit.interval_end_states())[orbit.flown_indices]
    ref = orbit.interval_end_states()[:, orbit.flown_indices]
    worst_vs_resim = worst_vs_nodes = 0.0
    for k in range(len(orbit.starts)):
        t0, t1 = orbit.starts[k], orbit.starts[k] + orbit.lengths[k]
        f = flyer(ref[k], orbit.p, t0, t1)
        assert f.trajectory.completed
        xe = f.boundary_states[-1]
        worst_vs_resim = max(worst_vs_resim, np.max(np.abs(xe - ends[k + 1][orbit.flown_indices]) / scales))
        worst_vs_nodes = max(worst_vs_nodes, np.max(np.abs(xe - ref[k + 1]) / scales))
    assert worst_vs_resim < 1e-6  # 5e-9 measured
    # so the law's mismatch to the nodes is resimulate's, up to that 1e-6 difference
    # (every state is free here, so the flown states are all the transcription's)
    assert len(orbit.flown_indices) == tr.nx
    assert worst_vs_nodes == pytest.approx(err_resim, abs=2e-6)
    assert worst_vs_nodes < 1e-2  # the coarse grid's discretisation error (~1e-4)


def test_open_loop_drifts_at_the_unstable_floquet_rate(solved, orbit, open_loop_multipliers):
    """Flown open loop over the whole period from the optimal initial state, the law
    reproduces ``resimulate(restart=False)`` (the solve's drift figure) and the
    deviation grows at the rate of the unstable multiplier."""
    prob, sol = solved
    # no stop at ground contact: the comparison is with an integration that has none
    opts = FlightOptions(rtol=1e-10, atol=1e-12, stop_on_ground=False)
    rep = open_loop_report(orbit, periods=1, options=opts, floquet=False)
    drift, _ = resimulate(sol.transcription, sol.nodes)
    # one period amplifies integration differences by ~1e7: 1e-10 tolerances leave ~1e-3
    assert rep.mismatch_one_period == pytest.approx(drift, rel=0.05)
    assert rep.mismatch_one_period > 1.0  # far off the orbit after one period
    assert rep.fit_points >= 3
    mu_max = float(np.max(np.abs(open_loop_multipliers.multipliers)))
    # the fitted exponent and the Floquet exponent agree within 25 % (10 % measured:
    # the deviation starts as a discretisation error spread over every mode, so the
    # unstable mode dominates only after a few intervals of the fit window)
    fitted, floquet = np.log(rep.growth_per_period), np.log(mu_max)
    assert abs(fitted - floquet) < 0.25 * floquet, (rep.growth_per_period, mu_max)


def test_tvlqr_stabilises_the_orbit(orbit, gains, open_loop_multipliers):
    open_mu = open_loop_multipliers
    closed_mu = orbit_multipliers(OptimalControlLaw(orbit, gains), options=MONODROMY)
    assert np.max(np.abs(open_mu.multipliers)) > 10.0  # ~2.5e7 measured
    assert not open_mu.stable
    # the chain integrators of the replayed decisions are neutral open loop (mu = 1)
    n_chain = len(orbit.free_chain_states)
    assert np.sum(np.isclose(np.abs(open_mu.multipliers), 1.0, atol=1e-6)) == n_chain
    # all inside the unit circle with margin (0.67 measured on 16 intervals)
    assert closed_mu.spectral_radius < 0.9, closed_mu.summary()
    assert closed_mu.stable
    # the backward Riccati sweep contracts by |mu_cl|^2 per period (its error obeys
    # dP(0) = M_cl' dP(T) M_cl): the observed rate is the same slowest mode (0.45 vs
    # 0.448 measured; 10 % allows for the sweep not being fully asymptotic)
    rate = gains.history[-1] / gains.history[-2]
    assert rate == pytest.approx(closed_mu.spectral_radius**2, rel=0.1)


def test_closed_loop_tracks_the_nominal_orbit(orbit, gains):
    """On the nominal plant the closed loop stays on the collocation orbit to the
    discretisation error (the feedback only corrects it)."""
    rep = tracking_run(
        OptimalControlLaw(orbit, gains), periods=2, options=FlightOptions(rtol=1e-8, atol=1e-10)
    )
    assert rep.flight.trajectory.completed
    assert rep.max_error < 1e-2  # discretisation error ~1e-4 of the 16-interval grid
    # the OCP value is the collocation quadrature, the flight a trapezoidal mean of
    # the simulated pull: they differ by the coarse grid's discretisation (~0.3 %)
    assert rep.mean_objective == pytest.approx(orbit.objective, rel=1e-2)


def _perturbed_run(orbit, gains, periods):
    return tracking_run(
        OptimalControlLaw(orbit, gains),
        periods=periods,
        wind="shear_gust",
        parameter_factors={"aero.Czalpha": 1.1},
        options=FlightOptions(rtol=1e-8, atol=1e-10),
    )


def _period_peaks(orbit, rep) -> np.ndarray:
    """Largest relative deviation from x*(tau) in each period flown."""
    tr = rep.flight.trajectory
    dev = relative_deviation(orbit, tr.tau, tr.y)
    k = np.minimum((tr.tau / orbit.period).astype(int), int(round(rep.periods)) - 1)
    return np.array([dev[k == i].max() for i in range(int(round(rep.periods)))])


def _check_bounded(orbit, rep) -> None:
    """Bounded tracking: the flight completes (no ground contact, no blow-up), the
    RMS relative deviation stays below 2 (the states within twice their own orbit
    magnitude of x*: about 0.7 is measured, the wind at the kite being ~10 % stronger
    than the nominal and gusting by 10 %) and the deviation does not grow: the peak of
    the last period is at most twice the largest peak of the first two."""
    assert rep.flight.trajectory.completed, rep.flight.trajectory.message
    assert rep.rms_error < 2.0, rep.summary()
    peaks = _period_peaks(orbit, rep)
    assert peaks[-1] <= 2.0 * peaks[:2].max(), peaks


def test_closed_loop_bounded_under_gust_and_parameter_error(orbit, gains):
    """LAKSA's gusty, sheared wind (type 1) and a 10 % larger lift slope on the plant
    only (the controller keeps the nominal model). Open loop the nominal orbit already
    ends on the ground shortly after one period."""
    rep = _perturbed_run(orbit, gains, periods=3)
    _check_bounded(orbit, rep)
    assert np.isfinite(rep.mean_objective)


def _decision_function(law, orbit) -> ca.Function:
    """Decisions the law applies at ``(tau, x = [y; z_free])``."""
    m = orbit.model
    tau, p = ca.SX.sym("tau"), ca.SX.sym("p", len(orbit.p))
    y, z = ca.SX.sym("y", m.n_states), ca.SX.sym("z", len(orbit.free_chain_states))
    v = law.reference_decisions(LawContext(m, tau, y, z, p))
    return ca.Function("v", [tau, ca.vertcat(y, z), p], [v])


def test_saturated_feedback_clips_the_decisions_to_their_limits(orbit, gains):
    """Limits at 1.1 x the optimal decisions' peak, states perturbed off the orbit by 5 %
    of their magnitude: the unclipped feedback exceeds the limits at some of the points,
    the clipped law never does, and both agree wherever the unclipped one is within.

    Flown, such a clipped loop does not hold this orbit under the gust and the 10 %
    lift-slope error of the tests below: with limits at 1.5 x or 3 x the peak and input
    weights r = 0.01, 0.1 or 1 it crashes within a period (measured), sooner than the
    open loop. The orbit is open-loop unstable, and with bounded decisions (here the
    second derivatives of bar angle and power ratio) only a bounded neighbourhood of it
    can be brought back by any feedback; clipping a linear feedback does worse still
    where several integrators lie between decision and state (Sussmann and Yang, 1991).
    Holding the orbit under limits needs a constrained tracker (MPC) or nested
    saturations, not clipping."""
    peak = np.max(np.abs(orbit.nodes.V), axis=0)
    limits = (-1.1 * peak, 1.1 * peak)
    law = OptimalControlLaw(orbit, gains, limits)
    assert law.with_gains(gains).limits is limits and law.with_limits(None).limits is None
    clipped, free = _decision_function(law, orbit), _decision_function(law.with_limits(None), orbit)
    rng = np.random.default_rng(7)
    tau = np.linspace(0.0, orbit.period, 200, endpoint=False)
    X = np.array([orbit.x(t)[orbit.flown_indices] for t in tau])
    X = X * (1 + 0.05 * rng.standard_normal(X.shape))
    n = len(tau)
    V = np.asarray(clipped.map(n)(tau, X.T, np.tile(orbit.p, (n, 1)).T)).T
    U = np.asarray(free.map(n)(tau, X.T, np.tile(orbit.p, (n, 1)).T)).T
    assert np.all(V >= limits[0]) and np.all(V <= limits[1])
    over = (U < limits[0]) | (U > limits[1])
    assert 0 < over.mean() < 1  # the limits are active at some points, not all
    np.testing.assert_array_equal(V[~over], U[~over])
    np.testing.assert_array_equal(V[over], np.clip(U, *limits)[over])


def test_decision_limits_read_the_declared_bounds(solved, orbit):
    prob, _ = solved
    lo, hi = decision_limits(orbit, prob.ocp.spec.bounds)
    names = list(orbit.chains.decision_names)
    declared = {b.name: b for b in prob.ocp.spec.bounds if b.name in names}
    for i, name in enumerate(names):
        if name in declared:
            scale = orbit.model.si_factor(orbit.chains.quantity(name), orbit.p)
            assert (lo[i] * scale, hi[i] * scale) == pytest.approx(
                (declared[name].lower, declared[name].upper)
            )
        else:
            assert (lo[i], hi[i]) == (-np.inf, np.inf)


@pytest.mark.slow
def test_closed_loop_ten_periods_under_gust_and_parameter_error(orbit, gains):
    rep = _perturbed_run(orbit, gains, periods=10)
    _check_bounded(orbit, rep)
    # the mean pull stays within 50 % of the optimum's (the plant differs, ~-30 % seen)
    assert rep.mean_objective == pytest.approx(orbit.objective, rel=0.5)


# --- command line --------------------------------------------------------------------------


def _fly_cli(solved, tmp_path, capsys, feedback: str, periods: float) -> dict:
    prob, sol = solved
    folder = sol.save(tmp_path / "sol")
    out = tmp_path / "fly"
    argv = ["simulate", prob.name, "--law", str(folder), "--periods", str(periods), "--out", str(out)]
    assert main([*argv, "--no-plots", "--feedback", feedback]) == 0
    text = capsys.readouterr().out
    assert "mean objective" in text and ("TV-LQR" in text) == (feedback == "lqr")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["feedback"] == feedback and summary["status"] == "completed"
    assert summary["periods"] == pytest.approx(periods)
    traj = lk.Trajectory.load(out / "trajectory.npz")
    assert "bar_angle" in traj and traj.t[-1] == pytest.approx(periods * sol.period)
    return summary


def test_cli_saturate_says_which_decisions_it_clips(solved, tmp_path, capsys):
    # optimal_steering bounds the bar angle and its rate, not the jerks it decides
    prob, sol = solved
    folder = sol.save(tmp_path / "sol")
    argv = ["simulate", prob.name, "--law", str(folder), "--periods", "0.1", "--out", str(tmp_path / "f")]
    assert main([*argv, "--no-plots", "--saturate"]) == 0
    assert "decisions clipped to their declared bounds: none declared" in capsys.readouterr().out
    assert json.loads((tmp_path / "f" / "summary.json").read_text())["saturated_decisions"] is True


def test_cli_flies_a_saved_law_open_loop(solved, tmp_path, capsys):
    summary = _fly_cli(solved, tmp_path, capsys, "none", 0.25)
    # a quarter period open loop: the discretisation error grown by the instability
    # stays below 1e-2 (~1e-3 measured)
    assert summary["max_tracking_error"] < 1e-2
    # the plain simulation still works
    prob = solved[0]
    assert main(["simulate", prob.name, "--end", "0.05", "--out", str(tmp_path / "plain"), "--no-plots"]) == 0


@pytest.mark.slow
def test_cli_flies_a_saved_law_with_lqr(solved, tmp_path, capsys):
    summary = _fly_cli(solved, tmp_path, capsys, "lqr", 1.0)
    assert summary["max_tracking_error"] < 1e-2  # nominal plant: the discretisation error


@pytest.mark.slow
def test_cli_floquet(solved, tmp_path, capsys):
    prob, sol = solved
    folder = sol.save(tmp_path / "sol")
    assert main(["floquet", str(folder), "--rtol", "1e-7", "--json", str(tmp_path / "mu.json")]) == 0
    data = json.loads((tmp_path / "mu.json").read_text())
    assert not data["open_loop"]["stable"] and data["closed_loop"]["stable"]


# --- a toy orbit with a known answer ------------------------------------------------------


def _oscillator():
    return one_dof_model(
        "damped_oscillator", lambda t, y, u: -y[0] - 0.1 * y[1] + u[0], outputs=("x_squared",)
    )


def test_tvlqr_on_an_equilibrium_is_the_steady_state_lqr():
    """An 'orbit' resting at an equilibrium: A, B are constant, the periodic Riccati
    solution is the algebraic one and K(tau) the constant CARE gain. Tolerance 1e-6:
    the Riccati integration tolerances (1e-10) and its periodicity test (1e-9)."""
    model = _oscillator()
    N, d, T = 5, 3, 4.0
    u_eq = 0.5  # push holding x = 0.5 at rest
    X = np.zeros((N, 2, d + 1))
    X[:, 0, :] = u_eq
    orbit = push_orbit(model, X, np.full((N, 1), u_eq), T, d)
    opts = LqrOptions(
        state_weight=2.0,
        input_weight=0.5,
        state_scales={"x": 1.0, "x_dot": 1.0},
        decision_scales={"push": 1.0},
        tol=1e-9,
        rtol=1e-10,
        atol=1e-12,
    )
    g = periodic_lqr(orbit, opts)
    A = np.array([[0.0, 1.0], [-1.0, -0.1]])
    B = np.array([[0.0], [1.0]])
    Q, R = 2.0 * np.eye(2), 0.5 * np.eye(1)
    P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    K = np.linalg.solve(R, B.T @ P)
    assert g.converged
    assert np.allclose(g.Q, Q) and np.allclose(g.R, R)
    for tau in np.linspace(0.0, 2 * T, 17):
        assert np.allclose(g.matrix(tau), K, rtol=1e-6, atol=1e-8), (tau, g.matrix(tau), K)
    # and the closed loop decays at the rate of A - B K
    law = OptimalControlLaw(orbit, g)
    mu = orbit_multipliers(law, options=FlightOptions(rtol=1e-10, atol=1e-12))
    expected = np.sort(np.abs(np.exp(np.linalg.eigvals(A - B @ K) * T)))
    assert np.allclose(np.sort(np.abs(mu.multipliers)), expected, rtol=1e-6)
    # the replay itself holds the equilibrium exactly
    f = Flyer(System(model, OptimalControlLaw(orbit)))(orbit.x0(), orbit.p, 0.0, T)
    assert np.max(relative_deviation(orbit, f.boundaries, f.boundary_states)) < 1e-12


def test_law_on_a_refined_nonuniform_grid():
    """A solution whose grid was refined (unequal intervals) flies like any other: each
    interval replayed by the law ends where ``resimulate`` ends, the saved law is the
    same law, and the TV-LQR along it converges and tracks the orbit."""
    prob = lk.load_problem("kite_surf/optimal_steering")
    sol = prob.solve(intervals=12, refine=1)
    assert sol.success and sol.stats["refinement"]["passes"][-1]["intervals"] > 12
    tr = sol.transcription
    assert np.ptp(tr.fractions) > 0  # unequal intervals
    orbit = OptimalOrbit.from_solution(sol)
    assert np.allclose(np.diff(orbit.starts), orbit.lengths[:-1], rtol=1e-12)
    _, ends = resimulate(tr, sol.nodes, restart=True)
    flyer = Flyer(System(orbit.model, OptimalControlLaw(orbit)))
    scales = state_scales(tr, orbit.interval_end_states())[orbit.flown_indices]
    ref = orbit.interval_end_states()[:, orbit.flown_indices]
    for k in range(0, len(orbit.starts), 5):
        f = flyer(ref[k], orbit.p, orbit.starts[k], orbit.starts[k] + orbit.lengths[k])
        xe = f.boundary_states[-1]
        assert np.max(np.abs(xe - ends[k + 1][orbit.flown_indices]) / scales) < 1e-6
    g = periodic_lqr(orbit, LQR)
    assert g.converged, g.history
    rep = tracking_run(OptimalControlLaw(orbit, g), periods=1, options=FlightOptions(rtol=1e-8, atol=1e-10))
    assert rep.flight.trajectory.completed and rep.max_error < 1e-2, rep.summary()
