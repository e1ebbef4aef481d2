"""Exact Newton and the equilibrium procedures of laksa_ocp.trim on small systems."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.trim import TrimOptions, equilibrium, newton, subset_residual_functions, trim
from tests.toy_models import one_dof_model


def _functions(expr, x):
    return ca.Function("r", [x], [expr]), ca.Function("j", [x], [ca.jacobian(expr, x)])


def test_newton_converges_quadratically_to_a_root():
    x = ca.SX.sym("x", 2)
    res, jac = _functions(ca.vertcat(x[0] ** 2 - 2, x[1] - x[0]), x)
    r = newton(res, jac, np.array([1.0, 0.0]), (), TrimOptions(tol=1e-14))
    np.testing.assert_allclose(r.y, [np.sqrt(2), np.sqrt(2)], rtol=1e-15)
    assert r.residual <= 1e-14 and r.history[0] > r.history[-1]


def test_newton_reports_a_singular_jacobian_and_keeps_the_iterate():
    x = ca.SX.sym("x", 2)
    res, jac = _functions(ca.vertcat(x[0] + x[1] - 1, 2 * x[0] + 2 * x[1] - 3), x)
    with pytest.raises(lk.ConvergenceError, match="singular") as err:
        newton(res, jac, np.zeros(2), ())
    np.testing.assert_array_equal(err.value.last_iterate, np.zeros(2))


def test_spring_equilibrium_of_a_toy_model():
    """x'' = -k (x - 1) + u: equilibrium x = 1 + u/k, x' = 0, eigenvalues +-i sqrt(k)."""
    m = one_dof_model("spring", lambda t, y, u: -4.0 * (y[0] - 1.0) + u[0])
    eq = equilibrium(m, np.zeros(0), np.array([2.0]), np.array([0.3, 0.2]))
    np.testing.assert_allclose(eq.y, [1.5, 0.0], atol=1e-14)
    np.testing.assert_allclose(np.sort(eq.eigenvalues.imag), [-2.0, 2.0], rtol=1e-12)
    assert eq.statespace.nstates == 2 and eq.residual <= 1e-11


def test_subset_trim_keeps_the_other_states_at_their_guess():
    """Free x only, equation dx'/dt = 0: x' stays at its guess (a moving equilibrium of
    the force balance)."""
    m = one_dof_model("spring", lambda t, y, u: -4.0 * (y[0] - 1.0) + u[0])
    r = trim(m, np.zeros(0), np.array([0.0]), np.array([0.0, 0.7]), free_states=["x"], residuals=["x_dot"])
    np.testing.assert_allclose(r.y, [1.0, 0.7], atol=1e-14)


def test_residuals_by_output_component_and_their_errors():
    m = lk.load_problem("point_mass").model
    res, jac = subset_residual_functions(m, ["x", "z"], ["aero_force[0]", "vz"])
    assert res.size1_out(0) == 2 and jac.size_out(0) == (2, 2)
    with pytest.raises(ValueError, match="give 'aero_force\\[k\\]'"):
        subset_residual_functions(m, ["x"], ["aero_force"])
    with pytest.raises(ValueError, match="component outside"):
        subset_residual_functions(m, ["x"], ["aero_force[3]"])
    with pytest.raises(ValueError, match="square"):
        subset_residual_functions(m, ["x", "z"], ["vz"])
