"""KiteFlex with the kite attitude measured from the tether frame, its implicit outputs,
and the circular-orbit cold start built on it.

The tether-frame Euler angles are another set of generalised coordinates for the same
mechanical system, so at the same physical state (positions, velocities, attitude and
angular velocity) every physical output must agree with LAKSA's Earth-frame build to
round-off; the equations of motion of both come from the same energies by AD.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.dynamics.kite_flex import kite_flex, tether_frame
from laksa_ocp.laws import ConstantControls
from laksa_ocp.mechanics.periodic_paths import periodic_derivative
from laksa_ocp.mechanics.rotations import euler_321, rot_x, rot_y, rot_z
from laksa_ocp.ocp.orbit_guess import CircularOrbit, orbit_states
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System

PHYSICAL = (
    "position_kite",
    "velocity_kite",
    "acceleration_kite",
    "angular_velocity_body",
    "angular_acceleration_body",
    "tensions",
    "aero_force",
    "aero_moment_body",
    "euler_angles",
    "rotor_power",
)


@pytest.fixture(scope="module")
def fly_gen():
    prob = lk.load_problem("kite_flex/fly_gen")
    opts = {**prob.model.options, "n_rods": 2}
    return prob, kite_flex(**opts), kite_flex(**{**opts, "attitude": "tether"})


def _to_tether_frame(earth, tether, y, u, p, N):
    """The tether-frame state of the Earth-frame state ``y`` (same physical state)."""
    nq = 2 * N + 3
    th, ps, ph = y[2 * N : 2 * N + 3]
    R_KE = np.asarray(ca.DM(rot_x(ph) @ rot_y(th) @ rot_z(ps)))
    R_TE = np.asarray(ca.DM(tether_frame(y[N - 1], y[2 * N - 1])))
    psi, theta, phi = np.asarray(ca.DM(euler_321(ca.DM(R_KE @ R_TE.T)))).ravel()
    yt = y.copy()
    yt[2 * N : 2 * N + 3] = (theta, psi, phi)

    def omega(model, state):
        return np.asarray(model.evaluate_outputs(0.0, state, u, p)["angular_velocity_body"])

    # omega is affine in the Euler rates: solve for the rates giving the same omega
    base = yt.copy()
    base[nq + 2 * N : nq + 2 * N + 3] = 0.0
    w0 = omega(tether, base)
    A = np.zeros((3, 3))
    for k in range(3):
        e = base.copy()
        e[nq + 2 * N + k] = 1.0
        A[:, k] = omega(tether, e) - w0
    yt[nq + 2 * N : nq + 2 * N + 3] = np.linalg.solve(A, omega(earth, y) - w0)
    return yt


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_tether_frame_attitude_is_the_same_physics(fly_gen, seed):
    """Random state of the fly-gen drone (4 rotors, 2 rods, controls on): all physical
    outputs, accelerations included, agree within 1e-12 of their size."""
    prob, earth, tether = fly_gen
    N, nq = 2, 7
    rng = np.random.default_rng(seed)
    y = np.asarray(earth.trim_guess, float)
    y[:nq] += 0.2 * rng.standard_normal(nq)
    y[nq:] = 0.3 * rng.standard_normal(y.size - nq)
    u = 0.05 * rng.standard_normal(earth.n_controls)
    yt = _to_tether_frame(earth, tether, y, u, prob.p, N)
    oe = earth.evaluate_outputs(0.3, y, u, prob.p)
    ot = tether.evaluate_outputs(0.3, yt, u, prob.p)
    for name in PHYSICAL:
        a, b = np.atleast_1d(oe[name]), np.atleast_1d(ot[name])
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(a))), name


def test_tether_frame_energy_conserved_without_air():
    """No air, fixed controls: the Jacobi energy is constant (1e-9 of |T| + |U|)."""
    prob = lk.load_problem("kite_flex/ground_gen")
    model = kite_flex(**{**prob.model.options, "n_rods": 2, "attitude": "tether"})
    p = prob.parameters.replace({"environment.air_density": 0.0}).vector()
    y0 = np.asarray(model.trim_guess, float)
    y0[2 * 2] = -0.4  # pitch relative to the tether frame
    y0[7:] = 0.05
    law = ConstantControls()
    traj = simulate(
        System(model, law), p, y0, np.linspace(0, 0.5, 6), SimulationOptions(rtol=1e-12, atol=1e-12)
    )
    assert traj.completed
    H = traj["jacobi_energy"]
    size = abs(traj["kinetic_energy"][0]) + abs(traj["potential_energy"][0])
    assert np.max(np.abs(H - H[0])) <= 1e-9 * size
    assert np.ptp(traj["kinetic_energy"]) > 1e-4 * size


def test_implicit_outputs_equal_explicit_ones():
    """Outputs fed the solved accelerations equal the explicit outputs (tensions and
    accelerations are the ones that use them)."""
    prob = lk.load_problem("kite_flex/fly_gen")
    m, p = prob.model, prob.p
    y = np.asarray(prob.initial_state())[: m.n_states] + 0.01
    u = np.asarray(prob.system.controls(0.0, np.asarray(prob.initial_state()), p)).ravel()
    ydot = m.rhs(0.0, y, u, p)
    explicit = m.output_function(0.0, y, u, p)
    implicit = m.output_function_implicit(0.0, y, u, p, ydot)
    for name, a, b in zip(m.output_names, explicit, implicit, strict=True):
        a, b = np.asarray(a), np.asarray(b)
        assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(a))), name


def test_periodic_derivative_is_spectral():
    t = np.arange(64) * 2.0 / 64
    f = np.sin(np.pi * t) + 0.3 * np.cos(3 * np.pi * t) + 2 * np.pi * t / 2.0
    df = periodic_derivative(f, 2.0, winding=2 * np.pi)
    exact = np.pi * np.cos(np.pi * t) - 0.9 * np.pi * np.sin(3 * np.pi * t) + np.pi
    assert np.max(np.abs(df - exact)) < 1e-12


def test_circular_orbit_states_fly_the_circle():
    """The AP2 guess: the states put the kite on the prescribed circle (1e-9 m, the
    1 mm bridle offset aside), move it at the ground speed (1e-4: the rotating 1 mm bridle),
    nose into the relative air (alpha = beta = 0) and wind the heading once."""
    prob = lk.load_problem("kite_flex/ap2_pumping")
    m, p = prob.model, prob.p
    orbit = CircularOrbit(
        axis_elevation=np.radians(45), cone_angle=np.radians(15), ground_speed=15.0, radius=200.0
    )
    Y, T, windings = orbit_states(m, p, orbit, samples=128)
    assert windings == {"psi": -1}
    tau_s = m.reference_scales(p)[1]
    assert T * tau_s == pytest.approx(orbit.period, rel=1e-12)
    times = np.arange(128) * orbit.period / 128
    expected = orbit.positions(times)
    u = np.zeros(m.n_controls)
    for k in range(0, 128, 9):
        o = m.evaluate_outputs(k * T / 128, Y[k], u, p)
        assert np.max(np.abs(o["position_kite"] - expected[k])) < 2e-3  # the 1 mm bridle
        # the knot is on the circle; G, 1 mm off it, turns with the kite (|omega| l_b ~ 1e-3 m/s)
        assert np.linalg.norm(o["velocity_kite"]) == pytest.approx(15.0, rel=1e-4)
        assert abs(o["alpha"]) < 1e-4 and abs(o["beta"]) < 1e-4
        assert o["tether_axis_cosine"] > 0.7
