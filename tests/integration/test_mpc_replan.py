"""The ``shear_gust`` disturbance measured along the KiteSurf optimal orbit, the orbit
re-planned in the plant's sheared wind, and NMPC flights of it on the perturbed plant
(``kite_surf/optimal_steering``, one coarse solve of 16 intervals for the module)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.flight import FlightOptions, plant_model
from laksa_ocp.ocp.mpc import MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import mpc_run
from laksa_ocp.ocp.mpc_foresight import fly_with_foresight, foresight_orbit, with_known_parameters
from laksa_ocp.ocp.mpc_model import orbit_output
from laksa_ocp.ocp.mpc_replan import GUST, SHEAR, peak_ratios, replan_in_shear, wind_along_orbit
from laksa_ocp.ocp.reference import OptimalOrbit

PROBLEM = "kite_surf/optimal_steering"
LIFT_ERROR = {"aero.Czalpha": 1.1}


@pytest.fixture(scope="module")
def nominal():
    prob = lk.load_problem(PROBLEM)
    sol = prob.solve(intervals=16, refine=0)
    assert sol.success, sol.status
    return prob, sol, OptimalOrbit.from_solution(sol)


def test_wind_along_orbit_is_the_models_own_wind(nominal):
    """The shear factor measured along the orbit equals the wind that the model itself
    computes there once rebuilt with the ``shear_gust`` law and no gust (an independent
    path: the model's ``wind_velocity`` output); rounding only, hence 1e-9."""
    prob, _, orbit = nominal
    w = wind_along_orbit(orbit)
    names = list(orbit.model.parameter_names)
    p = np.array(orbit.p, float)
    p[names.index(GUST)] = 0.0
    sheared = replace(orbit, model=plant_model(orbit.model, "shear_gust"), p=p)
    factor = -orbit_output(sheared, "wind_velocity", comp=0) / w.design_speed
    assert w.shear_min == pytest.approx(factor.min(), rel=1e-9)
    assert w.shear_max == pytest.approx(factor.max(), rel=1e-9)
    assert w.shear_min <= w.shear_mean <= w.shear_max
    # the kite flies at about 22 m, above the 10-m reference height: a stronger wind
    assert w.shear_min > 1.0
    assert w.gust_amplitude == pytest.approx(prob.parameters[GUST])
    assert w.gust_period == pytest.approx(2 * np.pi / prob.parameters["environment.gust_frequency"])
    assert w.period == pytest.approx(orbit.period * orbit.time_scale)


def test_wind_along_orbit_names_an_unknown_parameter(nominal):
    _, _, orbit = nominal
    with pytest.raises(KeyError, match="no parameter 'environment.nope'"):
        wind_along_orbit(orbit, {"environment.nope": 1.0})


@pytest.fixture(scope="module")
def replanned(nominal):
    prob, sol, orbit = nominal
    rp = replan_in_shear(prob, sol)
    assert rp.success, rp.steps
    return rp, OptimalOrbit.from_solution(rp.solution)


def _fly(orbit, nominal_orbit, prob, gust: float, periods: float):
    peak = np.max(np.abs(nominal_orbit.nodes.V), axis=0)
    T = nominal_orbit.period * nominal_orbit.time_scale
    ctrl = TrackingMpc(orbit, MpcOptions(sample_time=T / 64), prob.ocp.spec.bounds, (-1.5 * peak, 1.5 * peak))
    rep = mpc_run(
        ctrl,
        periods,
        parameters={GUST: gust},
        parameter_factors=LIFT_ERROR,
        options=FlightOptions(rtol=1e-7, atol=1e-9),
    )
    return ctrl, rep


@pytest.mark.slow
def test_replanned_orbit_in_the_shear(nominal, replanned):
    """The continuation in the shear exponent reaches the plant's 0.14; the downwind
    pull then scales with the dynamic pressure of the stronger wind (the orbit keeps its
    altitude: measured +25.4 % against 1.119^2 = +25.2 %; the 3 % band leaves room for
    the re-optimised shape), and its decisions stay well within 1.5 times the nominal
    peaks (measured 1.04 and 0.82): the 1.5x limit does not forbid the orbit."""
    prob, sol, orbit = nominal
    rp, new = replanned
    assert new.p[list(new.model.parameter_names).index(SHEAR)] == pytest.approx(prob.parameters[SHEAR])
    w = wind_along_orbit(orbit)
    assert rp.solution.objective / sol.objective == pytest.approx(w.shear_mean**2, rel=0.03)
    assert max(peak_ratios(new, orbit).values()) < 1.5


@pytest.mark.slow
def test_replanned_nmpc_holds_the_shear_and_the_lift_error(nominal, replanned):
    """One period on the plant with the shear and a 10 % larger lift slope (the gust
    off), decisions limited to 1.5 times their nominal peak: the NMPC tracking the
    re-planned orbit (which does not know the lift-slope error) completes with every
    step solved, keeps the hard limits and the soft bounds within 1 % of their scale,
    and pulls within 15 % of the re-planned optimum (measured +8 %: the larger lift
    slope pulls harder; the band is the error's own size plus margin)."""
    prob, _, orbit = nominal
    _, new = replanned
    ctrl, rep = _fly(new, orbit, prob, gust=0.0, periods=1)
    assert rep.trajectory.completed, rep.summary()
    assert not rep.failed_steps, rep.summary()
    worst = rep.worst_violation
    assert worst is None or worst.relative < 1e-2, rep.summary()
    assert rep.mean_objective / new.objective == pytest.approx(1.0, abs=0.15)
    lo, hi = ctrl.constraints.decision_lower, ctrl.constraints.decision_upper
    V = np.array([s.decision for s in rep.steps])
    assert np.all(V >= lo - 1e-12) and np.all(V <= hi + 1e-12)


@pytest.mark.slow
def test_the_gust_can_be_flown_at_1_5x_knowing_it(nominal, replanned):
    """The flight the NMPC does not find exists: with the gust and the lift-slope error
    known in advance (direct collocation on the plant's own dynamics over two periods
    from the orbit's start, 16 intervals a period, every declared bound hard, the
    decisions within 1.5 times their nominal peaks), IPOPT converges; each interval
    re-integrated from its node with CVODES ends within 5e-2 of the next node
    (measured 2e-2: the 16-interval grid's own accuracy, as the OCP's) and the
    decisions stay within the limits, which the flight needs (measured: at a limit
    on most intervals)."""
    prob, _, orbit = nominal
    _, new = replanned
    r = fly_with_foresight(
        new,
        prob.ocp.spec,
        factor=1.5,
        peaks_of=orbit,
        periods=2,
        parameters={GUST: prob.parameters[GUST]},
        parameter_factors=LIFT_ERROR,
    )
    assert r.success, r.summary()
    assert r.resimulation_error < 5e-2, r.summary()
    # IPOPT keeps bounds to 1e-8 absolute on the dimensionless decisions, ~1e-6 of
    # their peaks here (measured 1.5000011)
    assert r.peak_used <= 1.5 * (1 + 1e-4), r.summary()
    assert r.at_limit > 0.1, r.summary()


@pytest.mark.slow
def test_nmpc_flies_the_gust_at_1_5x_tracking_the_foresight_plan(nominal, replanned):
    """With a reachable reference the NMPC flies what it crashes on when tracking the
    orbit: the foresight flight over three periods as its reference, the gust previewed
    in its model (the lift-slope error still unknown, the disturbance estimate on),
    a horizon of 30 samples and 3 SQP iterations per sample: two periods complete on
    the plant with the gust and the lift error, decisions within 1.5x their nominal
    peaks (hard), no failed QP (measured: RMS deviation from the plan 0.13)."""
    prob, _, orbit = nominal
    _, new = replanned
    gust = prob.parameters[GUST]
    plant = {"parameters": {GUST: gust}, "parameter_factors": LIFT_ERROR}
    flight = fly_with_foresight(new, prob.ocp.spec, factor=1.5, peaks_of=orbit, periods=3, **plant)
    assert flight.success, flight.summary()
    plan = foresight_orbit(flight, with_known_parameters(new, {GUST: gust}))
    peak = np.max(np.abs(orbit.nodes.V), axis=0)
    T = orbit.period * orbit.time_scale
    options = MpcOptions(horizon=30, sample_time=T / 64, iterations=3)
    ctrl = TrackingMpc(plan, options, prob.ocp.spec.bounds, (-1.5 * peak, 1.5 * peak))
    rep = mpc_run(ctrl, 2 / 3, options=FlightOptions(rtol=1e-7, atol=1e-9), **plant)
    assert rep.trajectory.completed, rep.summary()
    assert not rep.failed_steps, rep.summary()
    lo, hi = ctrl.constraints.decision_lower, ctrl.constraints.decision_upper
    V = np.array([s.decision for s in rep.steps])
    assert np.all(V >= lo - 1e-12) and np.all(V <= hi + 1e-12)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="measured: with LAKSA's 10 % gust (period 10.5 s, 1.87 per cycle) on top, the "
    "re-planned orbit's NMPC at 1.5x the nominal peaks (N = 10, one SQP iteration, the orbit "
    "as reference) ends in an integrator failure after 0.69 periods (0.52 at disturbance gain 0, "
    "0.69 at 0.3; 0.59 with the gust previewed in its model; 0.38 previewed with N = 30 and 3 "
    "SQP iterations; with 5x limits two periods complete, not at 3x). The flight is "
    "possible: knowing the gust and the lift error, a flight of "
    "two periods within 1.5x and every bound exists (foresight collocation, RMS deviation 0.37 "
    "from the orbit, decisions at a limit on 88 % of the intervals), and the NMPC tracking that "
    "plan with N = 30 flies it (the test above; one SQP iteration per sample suffices, with "
    "N = 10 it crashes after 1.17-1.28 periods): the orbit itself is not a "
    "reachable reference at 1.5x",
)
def test_replanned_nmpc_holds_the_gust(nominal, replanned):
    prob, _, orbit = nominal
    _, new = replanned
    _, rep = _fly(new, orbit, prob, gust=prob.parameters[GUST], periods=2)
    assert rep.trajectory.completed, rep.summary()
