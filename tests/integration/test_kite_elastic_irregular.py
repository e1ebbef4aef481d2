"""Why ``irregular_3`` has no equilibrium: its mirror-symmetric relative is laterally neutral.

The model card (``models/kite_elastic/README.md``, "Limitation") reports continuations
from the symmetric train to the file's tether masses, lengths, attachment and deflections
that fold at about 1.4 % of the way. This test pins the mechanism those folds rest on: the
symmetric train (equal lengths, tether 3 at the centre of kite 1, zero deflections, no
tether mass or drag) has an equilibrium with every tether taut, and its Jacobian is
singular to round-off in one direction, a sideways translation of the train; and (slow) the
fold of the branch in the tether mass, found by :func:`continue_equilibria`.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.branch_path import homotopy_path
from laksa_ocp.continuation import BranchOptions, continue_equilibria
from laksa_ocp.exceptions import ConvergenceError
from laksa_ocp.trim import TrimOptions, trim


@pytest.fixture(scope="module")
def symmetric_train():
    """The symmetric start set: the problem, ``massless(s)`` (its parameter vector with
    the tether density and drag coefficient scaled by ``s``) and the controls."""
    base = lk.load_problem("kite_elastic/irregular_3")
    model = base.model
    over = {"environment.gust_amplitude": 0.0}
    over.update({f"tether_{j}.natural_length": 100.0 for j in range(1, 7)})
    over.update({f"tether_3.down_{a}": 0.0 for a in "xyz"})
    problem = dataclasses.replace(base, parameters=base.parameters.replace(over))
    zero = {c.name: 0.0 for c in model.controls if "delta" in c.name}
    u = model.control_vector({**problem.law.frozen_controls(model), **zero}, problem.p)
    names = [s.name for s in model.parameters]

    def massless(scale: float) -> np.ndarray:
        p = np.array(problem.p, float)
        for j in range(1, 7):
            p[names.index(f"tether_{j}.density")] *= scale
            p[names.index(f"tether_{j}.drag_coefficient")] *= scale
        return p

    return problem, massless, u


def _force_balance(model):
    y = ca.SX.sym("y", model.n_states)
    u = ca.SX.sym("u", model.n_controls)
    p = ca.SX.sym("p", model.n_parameters)
    _, f = model.implicit(0.0, y, u, p)
    return ca.Function("f", [y, u, p], [f]), ca.Function("J", [y, u, p], [ca.jacobian(f, y)])


def _symmetric_equilibrium(problem, massless, u) -> np.ndarray:
    """The massless symmetric train's equilibrium, Newton on the force balance."""
    model = problem.model
    # LAKSA's symmetric presolve at 1e-3 of the tether mass gives the guess (its explicit
    # residual stalls near 1e-7 there: the mass equations are divided by the tiny masses)
    free, eqs = model.trim_presolve
    try:
        y = trim(
            model, massless(1e-3), u, options=TrimOptions(line_search=False), free_states=free, residuals=eqs
        ).y
    except ConvergenceError as exc:
        y = exc.last_iterate
    # Newton on the force balance E ydot = f with massless tether nodes (E singular, f fine)
    f, jac = _force_balance(model)
    p0 = massless(0.0)
    for _ in range(20):
        r = np.ravel(np.array(f(y, u, p0)))
        if np.max(np.abs(r)) < 1e-10:
            break
        y = y - np.linalg.solve(np.array(jac(y, u, p0)), r)
    return y


@pytest.fixture(scope="module")
def symmetric_equilibrium(symmetric_train) -> np.ndarray:
    return _symmetric_equilibrium(*symmetric_train)


def test_symmetric_train_is_laterally_neutral(symmetric_train, symmetric_equilibrium):
    problem, massless, u = symmetric_train
    model = problem.model
    y = symmetric_equilibrium
    f, jac = _force_balance(model)
    p0 = massless(0.0)
    # forces are O(1) (units of the weight of kite 1); round-off leaves ~1e-11
    assert np.max(np.abs(np.ravel(np.array(f(y, u, p0))))) < 1e-9
    tensions = model.evaluate_outputs(0.0, y, u, p0)
    lowest = min(float(np.min(tensions[f"tether{j}_tensions"])) for j in range(1, 7))
    assert lowest > 50.0  # N: every tether taut (about 116 to 254 N), nothing slack
    # mirror-symmetric: no lateral offset, roll or yaw of any kite
    lateral = [model.state_index(f"kite{k}_{s}") for k in (1, 2, 3) for s in ("y", "phi", "psi")]
    assert np.max(np.abs(y[lateral])) < 1e-8
    # near-singular: 1.5e-10 observed (LAKSA's kite gives its trains almost no lateral
    # stiffness: the symmetric train_2 and train_10 trims have 4e-10 and 5e-12)
    _, sv, vt = np.linalg.svd(np.array(jac(y, u, p0)))
    assert sv[-1] / sv[0] < 1e-8
    # ... along a sideways translation: the y positions carry most of the null vector
    ys = [i for i, n in enumerate(model.state_names) if n.endswith("_y")]
    assert np.sum(vt[-1][ys] ** 2) > 0.9


@pytest.mark.slow
def test_tether_mass_asymmetry_folds(symmetric_train, symmetric_equilibrium):
    """From the symmetric train, the tether mass and drag scaled by s: the branch folds at
    s = 0.0139 (the same fold as a force-balance continuation finds), well short of the
    real tether (s = 1)."""
    problem, massless, u = symmetric_train
    model = problem.model
    f, jac = _force_balance(model)
    # the first point off the symmetric state, at s = 1e-4: a small step along the
    # near-null (sideways) vector puts Newton on the branch (either sign of the vector)
    s0 = 1e-4
    p1 = massless(s0)
    _, _, vt = np.linalg.svd(np.array(jac(symmetric_equilibrium, u, massless(0.0))))
    y = symmetric_equilibrium + 0.01 * vt[-1]
    for _ in range(30):
        r = np.ravel(np.array(f(y, u, p1)))
        if np.max(np.abs(r)) < 1e-11:
            break
        y = y - np.linalg.solve(np.array(jac(y, u, p1)), r)
    assert np.max(np.abs(np.ravel(np.array(f(y, u, p1))))) < 1e-9
    path = homotopy_path(model, p1, u, massless(1.0), u)
    # the mass equations are divided by the tiny tether masses, so the residual dy/dtau
    # floors at ~1e-10 / sigma (1.7e-6 at s = 1e-4, observed): accept stalls below 1e-5
    options = BranchOptions(tol=1e-9, stall_accept=1e-5, max_points=6000, compile=False)
    branch = continue_equilibria(model, path, 0.0, 1.0, y, options=options)
    s_of = lambda lam: s0 + np.asarray(lam) * (1.0 - s0)  # noqa: E731
    folds = [b for b in branch.bifurcations if b.kind == "fold"]
    assert branch.status == "turned_back" and len(folds) == 1
    # the fold: 0.013898 (force-balance continuation) and 0.013899 (this one, from s = 0.006)
    assert 0.0135 < s_of(folds[0].value) < 0.0143
    assert np.max(s_of(branch.values)) < 0.0143  # no equilibrium of this branch beyond it
    # a real eigenvalue crosses zero there: unstable before the fold, stable after it
    assert not branch.stable[0] and branch.stable[-1]
    # ... by which point the train has been pushed sideways out of its symmetric plane
    k = int(np.argmax(s_of(branch.values)))
    kite_y = [branch.y[k][model.state_index(f"kite{i}_y")] for i in (1, 2, 3)]
    scale = model.reference_scales(problem.p)[0]
    assert min(abs(v) for v in kite_y) * scale > 20.0  # m (observed 35, 67 and 67)
