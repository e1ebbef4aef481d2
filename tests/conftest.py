"""Shared test helpers: reference data access."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"

#: the point-mass crosswind loop from its declared start alone: the light fixture of the
#: tests that need one of its solutions (the bundled file compares four starts)
TRACTION_LOOP_ONE_START = str(DATA / "point_mass" / "traction_loop_one_start.toml")

# The suite runs the model functions in CasADi's interpreter unless LAKSA_OCP_COMPILE is
# set: compiling every model structure the tests build would dominate a run with an
# empty compile cache. The compiled path has its own tests (tests/unit/test_native.py,
# tests/integration/test_compiled_path.py, which ask for it explicitly), and
# `LAKSA_OCP_COMPILE=1 python -m pytest` runs every test on it.
os.environ.setdefault("LAKSA_OCP_COMPILE", "0")


def load_reference(model: str, case: str, name: str) -> dict:
    """Read ``tests/data/<model>/<case>/<name>.json``."""
    with open(DATA / model / case / f"{name}.json") as fh:
        return json.load(fh)


def complex_array(d: dict) -> np.ndarray:
    """``{"re": [...], "im": [...]}`` -> complex array."""
    return np.asarray(d["re"]) + 1j * np.asarray(d["im"])


def sort_eigenvalues(lam: np.ndarray) -> np.ndarray:
    """Sort by real part then imaginary part, descending."""
    lam = np.asarray(lam)
    return lam[np.lexsort((-lam.imag, -lam.real))]


@pytest.fixture
def reference():
    return load_reference


def assert_ocp_bounds_hold(prob, sol) -> None:
    """Every bound an ``[ocp]`` section declares holds on the solution.

    Bounds on outputs are enforced at the collocation points (nodes 1..d of each
    interval), bounds on states and decisions at every node; IPOPT's constraint
    tolerance allows violations of ~1e-8 relative, the check allows 1e-6.
    """
    tj = sol.trajectory
    colloc = np.ones(len(tj.tau), bool)
    colloc[:: prob.ocp.spec.collocation.degree + 1] = False  # interval starts
    colloc[-1] = False
    for b in prob.ocp.spec.bounds:
        v = np.asarray(tj.signals[b.name])
        v = v if b.component is None else v[:, b.component]
        v = v[colloc] if b.name in prob.model.output_names else v
        slack = 1e-6 * max(1.0, float(np.max(np.abs(v))))
        assert np.all(v >= b.lower - slack) and np.all(v <= b.upper + slack), b


def assert_loop_closes(prob, sol) -> None:
    """The periodic solution closes: every state returns to its start to 1e-8, except
    the angles ``[ocp] windings`` declares, which advance by their 2 pi n, and the
    period lies within the declared horizon bounds."""
    jump = sol.nodes.XN - sol.nodes.X[0, :, 0]
    spec = prob.ocp.spec
    expected = np.zeros_like(jump)
    for name, turns in dict(spec.windings).items():
        expected[prob.model.state_index(name)] = 2 * np.pi * turns
    np.testing.assert_allclose(jump, expected, rtol=0, atol=1e-8)
    h = spec.horizon
    assert h.lower - 1e-6 <= sol.period <= h.upper + 1e-6
