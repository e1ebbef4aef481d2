"""Every bundled problem loads, and those with an [expected] table reproduce it."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.resources import bundled_problems

PROBLEMS = bundled_problems()


@pytest.mark.parametrize("name", PROBLEMS)
def test_problem_loads_and_has_a_finite_rhs(name):
    prob = lk.load_problem(name)
    x0 = prob.initial_state()
    assert x0.shape == (prob.system.n_states,)
    assert np.all(np.isfinite(prob.rhs(0.0, x0)))
    assert prob.about.get("title") and prob.about.get("source")


@pytest.mark.parametrize("name", PROBLEMS)
def test_expected_equilibrium(name):
    """The [expected] equilibrium numbers (LAKSA's) of each problem that has them:
    ``equilibrium_state`` (a prefix of the state in LAKSA order) or
    ``equilibrium_gamma``/``equilibrium_theta``, within ``equilibrium_tolerance``."""
    prob = lk.load_problem(name)
    exp = prob.expected
    if "equilibrium_state" not in exp and "equilibrium_gamma" not in exp:
        pytest.skip("no [expected] equilibrium in this problem")
    eq = prob.equilibrium()
    tol = exp["equilibrium_tolerance"]
    if "equilibrium_state" in exp:
        ref = np.asarray(exp["equilibrium_state"])
        assert np.max(np.abs(eq.y[: ref.size] - ref)) < tol
    else:
        assert abs(eq.y[prob.model.state_index("gamma")] - exp["equilibrium_gamma"]) < tol
        assert abs(eq.y[prob.model.state_index("theta")] - exp["equilibrium_theta"]) < tol
    if "unstable_eigenvalue" in exp:
        assert np.isclose(eq.eigenvalues.real.max(), exp["unstable_eigenvalue"], rtol=1e-5)
    if "slowest_eigenvalue" in exp:
        assert np.isclose(eq.eigenvalues.real.max(), exp["slowest_eigenvalue"], rtol=1e-5)
