"""The shared physics of laksa_ocp.mechanics against closed forms."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from laksa_ocp.mechanics import aero
from laksa_ocp.mechanics.atmosphere import density_ratio, isa_density_ratio
from laksa_ocp.mechanics.lagrange import generalized_forces, lagrange_equations
from laksa_ocp.mechanics.linalg import spd_solve
from laksa_ocp.mechanics.rotations import body_angular_velocity, euler_321, rot_x, rot_y, rot_z
from laksa_ocp.mechanics.tether import spring_damper_tension, two_line_tensions
from laksa_ocp.mechanics.wind import wind_velocity


def _num(expr) -> np.ndarray:
    return np.asarray(ca.evalf(expr), float)


def _scalar(expr) -> float:
    return float(_num(expr).ravel()[0])


def test_spd_solve_keeps_the_digits_of_an_ill_scaled_mass_matrix():
    """A mass matrix with inertias from 1 to 1e-5 (cond ~ 1e6): the Jacobi-scaled
    Cholesky solves it to round-off of the scaled system (1e-12 relative)."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.standard_normal((5, 5)))
    S = np.diag([1.0, 0.3, 1e-2, 1e-4, 1e-5])
    M = np.sqrt(S) @ (Q @ np.diag([1.0, 2.0, 0.5, 1.5, 0.8]) @ Q.T) @ np.sqrt(S)
    F = rng.standard_normal(5)
    Ms, Fs = ca.SX.sym("M", 5, 5), ca.SX.sym("F", 5)
    x = np.asarray(ca.Function("s", [Ms, Fs], [spd_solve(Ms, Fs)])(M, F)).ravel()
    ref = np.linalg.solve(M, F)
    assert np.max(np.abs(x - ref) / np.abs(ref)) < 1e-10
    assert np.max(np.abs(M @ x - F)) < 1e-12 * np.max(np.abs(F))


def test_lagrange_equations_of_a_pendulum():
    """T = qdot^2/2, U = -cos q: M = 1, F = -sin q (no hand-written derivative)."""
    q, qd = ca.SX.sym("q"), ca.SX.sym("qd")
    eom = lagrange_equations(0.5 * qd**2, -ca.cos(q), q, qd, ca.SX(0))
    f = ca.Function("f", [q, qd], [eom.M, eom.F])
    M, F = f(0.7, 0.3)
    assert float(M) == 1.0 and float(F) == pytest.approx(-np.sin(0.7), rel=1e-15)


def test_generalized_forces_of_a_force_on_a_point():
    """A force f at a point of velocity v = J qdot gives Q = J^T f."""
    qd = ca.SX.sym("qd", 2)
    J = ca.DM([[1.0, 2.0], [0.0, 3.0], [4.0, 0.0]])
    f = ca.DM([1.0, -1.0, 0.5])
    Q = generalized_forces(qd, forces=[(f, J @ qd)])
    np.testing.assert_allclose(_num(Q).ravel(), (np.asarray(J).T @ np.asarray(f)).ravel())


def test_rotations_are_orthogonal_and_euler_angles_invert_them():
    psi, theta, phi = 0.4, -0.3, 1.1
    R = _num(rot_x(phi) @ rot_y(theta) @ rot_z(psi))
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(_num(euler_321(ca.DM(R))).ravel(), [psi, theta, phi], atol=1e-14)


def test_body_angular_velocity_of_a_yaw_rotation():
    """Frame turning about z at rate psi_dot: omega = (0, 0, psi_dot) in its own axes."""
    a, ad = ca.SX.sym("a"), ca.SX.sym("ad")
    w = ca.Function("w", [a, ad], [body_angular_velocity(rot_z(a), a, ad)])
    np.testing.assert_allclose(np.asarray(w(0.6, 2.5)).ravel(), [0.0, 0.0, 2.5], atol=1e-15)


@pytest.mark.parametrize("rule", ["laksa", "no_compression", "smooth"])
def test_tether_is_slack_below_its_natural_length(rule):
    T = _scalar(spring_damper_tension(ca.DM(-0.01), ca.DM(0.0), ca.DM(100.0), ca.DM(0.1), rule=rule))
    assert abs(T) < 1e-30 if rule != "smooth" else abs(T) < 1e-3


def test_tether_rules_differ_only_when_the_damper_pushes():
    args = (ca.DM(1e-3), ca.DM(-1.0), ca.DM(100.0), ca.DM(0.1))  # stretched, shortening fast
    laksa = _scalar(spring_damper_tension(*args, rule="laksa"))
    clipped = _scalar(spring_damper_tension(*args, rule="no_compression"))
    assert laksa == pytest.approx(100 * (1e-3 - 0.1)) and clipped == 0.0
    stretched = (ca.DM(0.05), ca.DM(0.0), ca.DM(100.0), ca.DM(0.1))
    smooth = _scalar(spring_damper_tension(*stretched, rule="smooth"))
    assert smooth == pytest.approx(100 * 0.05, rel=1e-12)  # far from the switch: the same law


def test_two_line_tensions_recover_the_combination():
    up, um = np.array([0.6, 0.8, 0.0]), np.array([0.0, 0.6, 0.8])
    load = 3.0 * up + 2.0 * um
    lp, lm = two_line_tensions(ca.DM(up), ca.DM(um), ca.DM(load))
    assert _scalar(lp) == pytest.approx(3.0) and _scalar(lm) == pytest.approx(2.0)


def test_isa_density_at_one_kilometre():
    """ISA: 1.1117 kg/m^3 at 1000 m over 1.2250 at sea level."""
    assert _scalar(isa_density_ratio(ca.DM(1000.0), ca.DM(9.80665))) == pytest.approx(
        1.1117 / 1.2250, abs=2e-4
    )
    assert density_ratio("constant", ca.DM(1000.0), ca.DM(9.81)) == 1.0
    with pytest.raises(ValueError, match="atmosphere"):
        density_ratio("tropical", ca.DM(0.0), ca.DM(9.81))


def test_shear_wind_is_the_reference_speed_at_the_reference_height():
    w = wind_velocity("shear_gust", 0.0, ca.DM(2.0), speed=3.0, shear_exponent=0.14, reference_height=2.0)
    np.testing.assert_allclose(_num(w).ravel(), [-3.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="wind type"):
        wind_velocity("storm", 0.0, ca.DM(1.0), speed=1.0)


def test_laksa_table_slots_and_its_side_force_quirk():
    d = {"Cybeta": 2.0, "Cydelta_r": 5.0, "Cmq": -3.0}
    quirk = aero.laksa_table(d)
    plain = aero.laksa_table(d, cy_rudder_in_elevator_slot=False)
    assert quirk.rows["CY"]["delta_e"][2] == 5.0 and quirk.rows["CY"]["delta_r"][2] == 0
    assert plain.rows["CY"]["delta_r"][2] == 5.0 and plain.rows["Cm"]["q"][2] == -3.0
