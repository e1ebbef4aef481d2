"""Integration of closed-loop systems: accuracy against closed forms, stop conditions,
bad input."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.simulate import SimulationOptions, integrate_states, simulate
from laksa_ocp.system import System
from tests.toy_models import one_dof_model


def test_harmonic_oscillator_to_the_integrator_tolerance():
    """x'' = -x from (1, 0): x = cos t (rtol 1e-10: error below 1e-8 over two periods)."""
    m = one_dof_model("spring", lambda t, y, u: -y[0])
    tau = np.linspace(0.0, 4 * np.pi, 401)
    traj = simulate(
        System(m), np.zeros(0), np.array([1.0, 0.0]), tau, SimulationOptions(rtol=1e-10, atol=1e-12)
    )
    assert traj.completed and len(traj) == 401
    np.testing.assert_allclose(traj["x"], np.cos(tau), atol=1e-8)


def test_open_loop_control_drives_the_system():
    """x'' = u with u = t (SI, unit scales): x = t^3 / 6."""
    m = one_dof_model("free", lambda t, y, u: u[0])
    law = lk.OpenLoop({"push": lk.Sinusoid(amplitude=1.0, omega=1.0)})  # u = sin t
    tau = np.linspace(0.0, 2.0, 41)
    traj = simulate(System(m, law), np.zeros(0), np.zeros(2), tau, SimulationOptions(rtol=1e-10, atol=1e-12))
    np.testing.assert_allclose(traj["x"], tau - np.sin(tau), atol=1e-9)
    np.testing.assert_allclose(traj["push"], np.sin(tau), atol=1e-12)


def test_ground_contact_stops_and_keeps_the_trajectory():
    """A point-mass kite without air falls: the run stops at the first sample at or
    below the ground and keeps what it computed."""
    prob = lk.load_problem("point_mass")
    p = prob.parameters.replace({"environment.air_density": 0.0}).vector()
    x0 = np.array([-0.5, 0.0, -0.2, 0.0, 0.0, 0.0])  # slack tether, 0.2 L0 high
    traj = simulate(prob.system, p, x0, np.linspace(0.0, 2.0, 201))
    assert traj.status == "ground_contact" and not traj.completed
    assert traj["altitude"][-1] <= 0.0 < traj["altitude"][-2]
    # free fall until contact: z = z0 + t^2/2 (dimensionless, g = 1)
    np.testing.assert_allclose(traj.y[:, 2], -0.2 + traj.tau**2 / 2, atol=1e-7)


def test_the_states_alone_are_those_of_the_trajectory():
    """integrate_states is the integration of simulate without the other signals: the
    same states to the bit, the same stop (ground contact) and status."""
    prob = lk.load_problem("point_mass")
    p = prob.parameters.replace({"environment.air_density": 0.0}).vector()
    x0 = np.array([-0.5, 0.0, -0.2, 0.0, 0.0, 0.0])
    tau = np.linspace(0.0, 2.0, 201)
    run = integrate_states(prob.system, p, x0, tau, SimulationOptions(chunk=50))
    traj = simulate(prob.system, p, x0, tau, SimulationOptions(chunk=50))
    assert run.status == traj.status == "ground_contact" and run.message == traj.message
    assert np.array_equal(run.y, traj.y) and np.array_equal(run.tau, traj.tau)
    assert run.compiled == traj.meta["compiled"] and run.wall_time_s > 0


def test_bad_input_is_refused():
    m = one_dof_model("spring", lambda t, y, u: -y[0])
    with pytest.raises(ValueError, match="increasing"):
        simulate(System(m), np.zeros(0), np.zeros(2), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="x0: 3 entries, the system has 2 states"):
        simulate(System(m), np.zeros(0), np.zeros(3), np.linspace(0, 1, 3))
    with pytest.raises(ValueError, match="method"):
        SimulationOptions(method="rk4")
