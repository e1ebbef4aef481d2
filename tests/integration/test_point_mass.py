"""The point-mass kite, added through the "adding a model" path: its physics checked
against closed forms, its simulation, and one small optimal-control problem. (The model
harness of tests/unit/test_model_harness.py runs over it as over every registered model.)"""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System
from tests.conftest import TRACTION_LOOP_ONE_START, assert_ocp_bounds_hold


@pytest.fixture(scope="module")
def problem():
    return lk.load_problem("point_mass")


def test_static_kite_balances_lift_drag_weight_and_tension(problem):
    """At rest in a uniform wind the lift is vertical and the drag downwind, so the tether
    lies along aero + weight: tan(elevation) = (mu V^2 C_L - 1) / (mu V^2 C_D), tension
    |aero + weight| (units m g), with C_D = C_D0 + k C_L^2 + C_D,t d l/(4 S)."""
    par = problem.parameters
    eq = problem.equilibrium()
    g, m, L0 = par["environment.gravity"], par["kite.mass"], par["tether.length"]
    q = 0.5 * par["environment.air_density"] * par["environment.wind_speed"] ** 2 * par["kite.area"]
    c_L = problem.model.nominal_controls["lift_coefficient"]
    c_D = par["aero.drag_coefficient"] + par["aero.induced_drag_factor"] * c_L**2
    c_D += par["tether.drag_coefficient"] * par["tether.diameter"] * L0 / (4 * par["kite.area"])
    lift, drag, weight = q * c_L, q * c_D, m * g
    # Newton's tolerance 1e-11 on the residual: the closed form holds to ~1e-9
    assert np.tan(eq.outputs["elevation"]) == pytest.approx((lift - weight) / drag, rel=1e-9)
    assert eq.outputs["tension_tether"] == pytest.approx(np.hypot(lift - weight, drag), rel=1e-9)
    assert eq.outputs["airspeed"] == pytest.approx(par["environment.wind_speed"], rel=1e-12)


def test_energy_is_conserved_without_air_and_damping(problem):
    """No air, no tether damping, fixed tether: gravity and the tension-only spring are
    conservative, so kinetic + potential energy stays constant while the kite swings and
    bounces on the tether (CVODES at rtol 1e-10: drift well below 1e-6)."""
    pars = problem.parameters.replace({"environment.air_density": 0.0, "tether.damping_time": 0.0})
    p = pars.vector()
    m = problem.model
    r0 = 1.0005 * np.array([-0.3, 0.1, -np.sqrt(0.9)])  # a taut tether, then a sideways push
    y0 = np.concatenate([r0, [0.0, 0.05, 0.0]])
    sys = System(m, lk.ConstantControls({"lift_coefficient": 0.0}))
    # the swing passes below the anchor's altitude: no ground stop for this check
    opts = SimulationOptions(rtol=1e-10, atol=1e-12, stop_on_ground=False)
    traj = simulate(sys, p, y0, np.linspace(0, 4.0, 161), opts)
    assert traj.completed
    total = traj["kinetic_energy"] + traj["potential_energy"]
    assert np.ptp(total) <= 1e-6 * np.max(np.abs(total))
    assert np.ptp(traj["tension_tether"]) > 0  # the tether did act


def test_symmetric_equilibrium_stays_symmetric(problem):
    """Flown from its equilibrium with the nominal controls the kite stays in the
    vertical plane of the wind (exact zeros stay zero with the sparse LU)."""
    traj = problem.simulate(end=5.0, step=0.05)
    assert traj.completed
    assert np.max(np.abs(traj["y"])) == 0.0 and np.max(np.abs(traj["vy"])) == 0.0
    eq = problem.equilibrium()
    np.testing.assert_allclose(traj.y[-1], eq.y, atol=1e-8)


@pytest.fixture(scope="module")
def loop():
    prob = lk.load_problem(TRACTION_LOOP_ONE_START)
    return prob, prob.solve()


def test_traction_loop_converges_periodic_within_bounds(loop):
    prob, sol = loop
    assert sol.success, sol.summary()
    assert_ocp_bounds_hold(prob, sol)
    tr = sol.trajectory
    # periodic: the last node is the first (IPOPT's constraint tolerance)
    np.testing.assert_allclose(tr.y[-1], tr.y[0], atol=1e-6)


def test_crosswind_loops_pull_far_more_than_the_static_kite(loop):
    """Crosswind motion raises the apparent wind: the mean tension must exceed the static
    kite's many times over (Loyd: by a factor of the order of (L/D)^2 ~ 25 at this
    kite's glide ratio), and stay below the crosswind bound 0.5 rho S C_L^3/C_D^2 V^2
    with C_L at its upper bound."""
    prob, sol = loop
    static = lk.load_problem("point_mass").equilibrium().outputs["tension_tether"]
    par = prob.parameters
    c_L = 1.0
    c_D = par["aero.drag_coefficient"] + par["aero.induced_drag_factor"] * c_L**2
    q = 0.5 * par["environment.air_density"] * par["environment.wind_speed"] ** 2 * par["kite.area"]
    bound = q * c_L * (c_L / c_D) ** 2 * (1 + (c_D / c_L) ** 2)
    assert 10 * static < sol.objective < bound
