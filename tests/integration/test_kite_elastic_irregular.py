"""Why ``irregular_3`` has no equilibrium: its mirror-symmetric relative is laterally neutral.

The model card (``models/kite_elastic/README.md``, "Limitation") reports continuations
from the symmetric train to the file's tether masses, lengths, attachment and deflections
that fold at about 1.4 % of the way. This test pins the mechanism those folds rest on: the
symmetric train (equal lengths, tether 3 at the centre of kite 1, zero deflections, no
tether mass or drag) has an equilibrium with every tether taut, and its Jacobian is
singular to round-off in one direction, a sideways translation of the train.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ConvergenceError
from laksa_ocp.trim import TrimOptions, trim


@pytest.fixture(scope="module")
def symmetric_train():
    """The symmetric start set: (problem, parameters without tether mass, controls)."""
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


def test_symmetric_train_is_laterally_neutral(symmetric_train):
    problem, massless, u = symmetric_train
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
