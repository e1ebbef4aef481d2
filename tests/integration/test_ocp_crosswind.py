"""The crosswind pumping cycles of LAKSA's ground-generation kite
(``kite_flex/crosswind_pumping``: loops; ``kite_flex/crosswind_pumping_eight``:
figure-eights), each from its own cold start with MUMPS. Every solve takes minutes on
two shared cores, so the module runs under ``pytest -m slow``; the pieces it is built
from (the cold starts, Loyd's limit, the plots, the problem declarations) are checked in
``test_crosswind.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.crosswind import loyd_limit, mean_elevation
from laksa_ocp.ocp.flight import orbit_multipliers, tracking_run
from laksa_ocp.ocp.mpc_replan import GUST, replan_in_shear
from laksa_ocp.ocp.optimal_law import OptimalControlLaw
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.tvlqr import periodic_lqr
from laksa_ocp.plotting import wind_window_angles
from laksa_ocp.resources import data_dir
from tests.conftest import assert_loop_closes, assert_ocp_bounds_hold

pytestmark = pytest.mark.slow

LOOPS = "kite_flex/crosswind_pumping"
EIGHTS = "kite_flex/crosswind_pumping_eight"
#: kite_flex/pumping_cycle's optimum (the yo-yo) in the same 15 m/s uniform wind
YO_YO = 429.15
#: the plant's aerodynamic error of the disturbed flights (unknown to the controller)
LIFT_ERROR = {"aero.Czalpha": 1.1}
REFERENCE_HEIGHT = "environment.reference_height"


def _mean_altitude(traj) -> float:
    return float(np.trapezoid(traj["altitude"], traj.t) / (traj.t[-1] - traj.t[0]))


def _alpha_range(prob) -> tuple[float, float]:
    (b,) = [b for b in prob.ocp.spec.bounds if b.name == "alpha"]
    return b.lower, b.upper


def _loyd(prob, sol):
    """Loyd's limit of the kite with the cos^3 of the cycle's mean elevation."""
    traj = sol.trajectory
    return loyd_limit(prob.model, prob.p, elevation=mean_elevation(traj), alpha_range=_alpha_range(prob))


def _check_cycle(prob, sol, loyd_fraction: float = 0.25) -> None:
    """What both variants must show: a converged, closed, bounded cycle whose mean power
    is at least ``loyd_fraction`` of Loyd's limit and ten times the yo-yo's, reeling out
    crosswind and in at low tension, whose controls re-integrate interval by interval
    within the refinement tolerance."""
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    assert_loop_closes(prob, sol)
    loyd = _loyd(prob, sol)
    assert sol.objective >= loyd_fraction * loyd.power, (sol.objective, loyd)
    assert sol.objective >= 10 * YO_YO
    # regression band: the spread of the local optima measured from perturbed cold starts
    # (the problem file's header), not a tolerance of one optimum
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])
    assert sol.period == pytest.approx(expected["period"], rel=expected["rel_tol"])
    assert sol.interval_errors.max() <= prob.ocp.spec.refinement.tolerance
    traj = sol.trajectory
    out = traj["reel_speed"] > 0
    assert 0.3 < np.mean(out) < 0.9  # both phases take a real share of the cycle
    tension = traj["tension_ground"]
    assert np.mean(tension[out]) > 2.0 * np.mean(tension[~out])  # depowered reel-in
    azimuth, _ = wind_window_angles(traj["position_kite"])
    assert azimuth.max() - azimuth.min() > 20.0  # crosswind, not a yo-yo


@pytest.fixture(scope="module")
def loops():
    prob = lk.load_problem(LOOPS)
    return prob, prob.solve()


def test_crosswind_loops_from_cold_start(loops):
    _check_cycle(*loops)


@pytest.fixture(scope="module")
def tracked(loops):
    orbit = OptimalOrbit.from_solution(loops[1])
    gains = periodic_lqr(orbit)
    assert gains.converged, gains.history
    return OptimalControlLaw(orbit, gains)


def test_crosswind_loops_fly_closed_loop(loops, tracked):
    """Floquet multipliers of the orbit with the periodic TV-LQR (all inside the unit
    circle: 0.043 at most measured on the declared grid) and ten nominal cycles at the
    OCP's power (5 %: the flight integrates the held decisions with CVODES, the OCP its
    collocation polynomials; +0.4 % measured on the declared grid)."""
    _, sol = loops
    closed = orbit_multipliers(tracked).multipliers
    assert np.max(np.abs(closed)) < 1.0
    nominal = tracking_run(tracked, periods=10)
    assert nominal.flight.trajectory.completed, nominal.summary()
    assert nominal.mean_objective == pytest.approx(sol.objective, rel=0.05), nominal.summary()


@pytest.mark.xfail(
    strict=True,
    reason="measured (declared grid): the nominal orbit's TV-LQR in the gusty shear (reference "
    "height at the cycle's mean altitude) ends in an integrator failure after 0.2 periods: low "
    "in the loop the shear (0.90) and the gust trough (0.905) together take 19 % off the design "
    "wind, the tracked reel keeps paying out (10.8 m/s against the orbit's 6.1), the tension "
    "falls from 445 to 81 N and the kite rolls over; each disturbance alone, shear with the "
    "lift-slope error and gust with it complete two periods. Tracking the orbit re-planned in "
    "the measured shear flies (test below)",
)
def test_crosswind_loops_fly_ten_cycles_in_gusty_shear(loops, tracked):
    """Ten cycles of the nominal orbit under LAKSA's sheared, gusty wind (10 % gust) with a
    10 % larger lift slope, the shear's reference height at the cycle's mean altitude (the
    design 15 m/s there), completing."""
    gusty = tracking_run(
        tracked,
        periods=10,
        wind="shear_gust",
        parameters={REFERENCE_HEIGHT: _mean_altitude(loops[1].trajectory)},
        parameter_factors=LIFT_ERROR,
    )
    assert gusty.flight.trajectory.completed, gusty.summary()
    assert gusty.periods == pytest.approx(10.0)


@pytest.fixture(scope="module")
def replanned_loops():
    """The declared-grid optimum re-planned in the plant's measured wind profile (the
    shear with its reference height at the cycle's mean altitude; the gust, which no
    controller can predict, and the lift-slope error left out) and its TV-LQR."""
    prob = lk.load_problem(LOOPS)
    sol = prob.solve(refine=0)
    assert sol.success, sol.summary()
    rp = replan_in_shear(prob, sol, parameters={REFERENCE_HEIGHT: _mean_altitude(sol.trajectory)})
    assert rp.success, rp.steps
    orbit = OptimalOrbit.from_solution(rp.solution)
    gains = periodic_lqr(orbit)
    assert gains.converged, gains.history
    return prob, OptimalControlLaw(orbit, gains)


def test_crosswind_loops_replanned_fly_ten_cycles_in_gusty_shear(replanned_loops):
    """The re-planned orbit tracked by its TV-LQR: ten cycles in the shear it was planned
    for at its optimum's power (5 %, as the nominal flight above: held decisions under
    CVODES against the collocation polynomials), then ten cycles with LAKSA's 10 % gust
    and a 10 % larger lift slope on the plant, completing and staying near the orbit: RMS
    relative deviation below 0.1, a tenth of the orbit's own magnitudes (measured 0.023).
    The power is at least the re-planned optimum's less 5 % (measured +15.0 %): neither
    part of the disturbance costs power on average, the larger lift slope pulls harder
    and the cube of the gust averages to 1 + 3 eps^2 / 2 = +1.5 %. No limits: the ground
    tension exceeds the OCP's 3 kN cap (6.4 kN measured) and the altitude its 50 m floor
    (31 m)."""
    prob, law = replanned_loops
    orbit = law.orbit
    closed = orbit_multipliers(law).multipliers
    assert np.max(np.abs(closed)) < 1.0
    planned = tracking_run(law, periods=10)
    assert planned.flight.trajectory.completed, planned.summary()
    assert planned.mean_objective == pytest.approx(orbit.objective, rel=0.05), planned.summary()
    gusty = tracking_run(
        law, periods=10, parameters={GUST: prob.parameters[GUST]}, parameter_factors=LIFT_ERROR
    )
    assert gusty.flight.trajectory.completed, gusty.summary()
    assert gusty.periods == pytest.approx(10.0)
    assert gusty.rms_error < 0.1, gusty.summary()
    assert gusty.mean_objective >= 0.95 * orbit.objective, gusty.summary()


def test_crosswind_loops_under_rounding(tmp_path):
    """Reproducibility on any machine: the cold start perturbed by 1e-12 relative (its
    ground speed) and MUMPS' BLAS on two threads, the rounding another machine brings.
    One start alone lands on one of several local optima within a few per cent (5119 and
    5356 W measured on the declared grid, see the problem file); the problem compares two
    starts on the coarse grid and continues the best ([ocp.multistart]), which must
    reach the declared start's optimum within 0.5 % (the band a bundled problem's optimum
    must hold on any machine; the declared start and the 1e-12-perturbed ones measured
    with two starts all ended at the same optimum, bench/ap2_reproducibility.md) and
    keep the quarter of Loyd's limit and the ten times the yo-yo."""
    prob = lk.load_problem(LOOPS)
    assert prob.ocp.multistart.select_on_coarse and prob.ocp.multistart.starts >= 2
    text = (data_dir("problems") / f"{LOOPS}.toml").read_text()
    speed = 'ground_speed = { value = 40.0, unit = "m/s" }'
    assert speed in text and "[ocp.solver]" not in text
    path = tmp_path / "perturbed.toml"
    path.write_text(
        text.replace(speed, 'ground_speed = { value = 40.00000000004, unit = "m/s" }').replace(
            "[ocp.homotopy]", "[ocp.solver]\nblas_threads = 2\n\n[ocp.homotopy]", 1
        )
    )
    perturbed = lk.load_problem(path)
    sol = perturbed.solve(refine=0)
    assert sol.success, sol.summary()
    assert sol.objective == pytest.approx(prob.ocp.expected["objective_declared"], rel=5e-3)
    assert sol.objective >= 0.25 * _loyd(perturbed, sol).power
    assert sol.objective >= 10 * YO_YO


def test_crosswind_figure_eights_from_cold_start():
    """The figure-eight variant from its own cold start; no angle winds over the cycle
    (``assert_loop_closes`` with ``windings = {}``: the heading returns). Held above 120 m
    the refined cycle reaches 0.251 of Loyd's limit at its mean elevation of 27.2 deg
    (measured, see the problem file). The band is 0.24: the crosswind cycles' local optima
    spread by about 4 % under 1e-12 perturbations of the start (5138-5356 W for the loops),
    and 0.96 x 0.251 = 0.241; the quarter itself is the measured optimum's, not a bound
    that holds on any machine."""
    prob = lk.load_problem(EIGHTS)
    assert dict(prob.ocp.spec.windings) == {}
    sol = prob.solve()
    _check_cycle(prob, sol, loyd_fraction=0.24)
