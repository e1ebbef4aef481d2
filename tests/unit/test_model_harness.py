"""One harness over every registered model: names, units, finite RHS at the defaults,
AD Jacobian against central differences, implicit form consistent with the explicit
ODE, outputs sized and named, default equilibrium found."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.quantities import QUANTITIES
from laksa_ocp.stability import jacobians

MODEL_NAMES = sorted(lk.MODELS)


@pytest.fixture(scope="module", params=MODEL_NAMES)
def default_problem(request):
    return lk.load_problem(request.param)


def test_names_units_and_descriptions(default_problem):
    m = default_problem.model
    for group in (m.states, m.controls, m.outputs):
        names = [v.name for v in group]
        assert len(names) == len(set(names))
        for v in group:
            assert v.quantity in QUANTITIES and v.unit and v.description
    for s in m.parameters:
        assert s.unit and s.description
    assert m.citation


def test_state_point(default_problem):
    """The trim guess with nominal controls gives a finite RHS and finite outputs."""
    m, p = default_problem.model, default_problem.p
    y = np.asarray(m.trim_guess, float)
    u = m.control_vector(None, p)
    assert np.all(np.isfinite(m.rhs(0.0, y, u, p)))
    for name, v in m.evaluate_outputs(0.0, y, u, p).items():
        assert np.all(np.isfinite(v)), name


def test_implicit_form_consistent(default_problem):
    """E(y) ydot = f(y) holds for the explicit ydot at a generic state."""
    m, p = default_problem.model, default_problem.p
    rng = np.random.default_rng(0)
    y = np.asarray(m.trim_guess, float) + 0.01 * rng.standard_normal(m.n_states)
    u = m.control_vector(None, p)
    E, f = (np.asarray(a) for a in m.implicit(0.3, y, u, p))
    ydot = m.rhs(0.3, y, u, p)
    assert np.allclose(E @ ydot, f.ravel(), rtol=1e-9, atol=1e-9 * np.max(np.abs(f)))


def test_ad_jacobian_vs_central_differences(default_problem):
    m, p = default_problem.model, default_problem.p
    rng = np.random.default_rng(1)
    y = np.asarray(m.trim_guess, float) + 0.01 * rng.standard_normal(m.n_states)
    u = m.control_vector(None, p)
    A, _ = jacobians(m, 0.3, y, u, p)
    h = 1e-6
    fd = np.empty_like(A)
    for j in range(m.n_states):
        e = np.zeros(m.n_states)
        e[j] = h
        fd[:, j] = (m.rhs(0.3, y + e, u, p) - m.rhs(0.3, y - e, u, p)) / (2 * h)
    # central differences carry O(h^2) truncation and O(eps/h) round-off
    assert np.max(np.abs(A - fd)) <= 1e-5 * max(1.0, np.max(np.abs(A)))


def test_default_equilibrium(default_problem):
    eq = default_problem.equilibrium()
    assert eq.residual < 1e-8
    assert eq.eigenvalues.shape == (default_problem.model.n_states,)
    assert eq.statespace.nstates == default_problem.model.n_states
    assert len(eq.modes) == default_problem.model.n_states


def test_model_is_immutable(default_problem):
    m = default_problem.model
    with pytest.raises(AttributeError):
        m.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        m.options["x"] = 1  # type: ignore[index]


def test_duplicate_names_rejected():
    m = lk.build_model("kite_surf")
    from dataclasses import replace

    with pytest.raises(lk.ModelError, match="duplicate state"):
        replace(m, states=m.states[:-1] + (m.states[0],))
