"""``OcpSpec.dynamics``: collocating the explicit ODE instead of the implicit form.

A point mass m = 4 pushed by a force, ``m x'' = F``, written implicitly as
``diag(1, m) y' = [x'; F]`` and explicitly as ``y' = [x'; F/m]``. The minimum-energy
rest-to-rest transfer over [0, 1] has the exact optimum F = m (6 - 12 t), mean F^2 = 12 m^2;
both forms describe the same dynamics, so on the same grid they must give the same NLP
solution (to the solver tolerance), and the explicit form must hand the NLP an identity
"mass matrix".
"""

from __future__ import annotations

import numpy as np
import pytest

from laksa_ocp.ocp import Bound, Collocation, Horizon, OcpSpec, SolverOptions, Term, Transcription, solve
from laksa_ocp.ocp.collocation import guess_from_samples
from tests.toy_models import one_dof_model

MASS = 4.0


def _point_mass():
    return one_dof_model(
        "point_mass", lambda t, y, u: u[0], mass=MASS, control_quantity="force", outputs=("push_squared",)
    )


def _transfer(dynamics: str):
    spec = OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "push_squared"}),),
        periodic=False,
        initial={"x": 0.0, "x_dot": 0.0},
        final={"x": 1.0, "x_dot": 0.0},
        free_controls=("push",),
        bounds=(Bound("push", -1000, 1000),),
        collocation=Collocation(intervals=8, degree=3),
        solver=SolverOptions(tol=1e-12, acceptable_tol=1e-11),
        dynamics=dynamics,
    )
    tr = Transcription(_point_mass(), np.zeros(0), spec)
    g = guess_from_samples(tr, 1.0, lambda s: (np.array([s, 0.0]), np.zeros(1)))
    return tr, solve(tr, g)


def test_explicit_and_implicit_forms_give_the_same_optimum():
    tr_i, sol_i = _transfer("implicit")
    tr_e, sol_e = _transfer("explicit")
    assert sol_i.success and sol_e.success
    # the NLPs are equivalent (the explicit rows are the implicit ones divided by m), so
    # the optima agree to the solver tolerance (1e-12) amplified by the conditioning
    assert sol_e.objective == pytest.approx(sol_i.objective, rel=1e-9)
    np.testing.assert_allclose(sol_e.nodes.V, sol_i.nodes.V, rtol=1e-7, atol=1e-7)
    # piecewise-constant forces on 8 intervals: O(h^2) above the exact 12 m^2 = 192
    # (the second-order convergence of this transfer is tested in test_collocation.py)
    assert sol_e.objective == pytest.approx(12 * MASS**2, rel=0.02)
    # both re-integrate with the explicit ODE to the integrator tolerance
    assert sol_e.interval_error < 1e-8 and sol_i.interval_error < 1e-8
    # the form reaches the NLP: identity E for explicit, diag(1, m) for implicit
    x, v, xd = np.array([0.3, 0.1]), np.array([2.0]), np.zeros(2)
    np.testing.assert_array_equal(np.array(tr_e.point(0.0, x, v, xd)[0]), np.eye(2))
    np.testing.assert_array_equal(np.array(tr_i.point(0.0, x, v, xd)[0]), np.diag([1.0, MASS]))


def test_unknown_dynamics_form_is_rejected():
    with pytest.raises(ValueError, match="dynamics must be one of"):
        OcpSpec(horizon=Horizon(fixed=1.0), objective=(Term("horizon"),), dynamics="semi")
