"""The periodic piecewise polynomials of an optimal orbit, with windings."""

from __future__ import annotations

import casadi as ca
import numpy as np

from laksa_ocp.ocp.reference import PiecewisePolynomial


def _poly(offsets=None) -> PiecewisePolynomial:
    rng = np.random.default_rng(0)
    starts, lengths = np.array([0.0, 0.4, 1.0]), np.array([0.4, 0.6, 0.5])
    return PiecewisePolynomial(starts, lengths, 1.5, rng.standard_normal((3, 2, 4)), offsets)


def test_offsets_add_one_turn_per_period():
    """A winding component gains its offset each period; numeric and symbolic agree."""
    f = _poly(np.array([0.0, -2 * np.pi]))
    g = _poly()
    tau = ca.SX.sym("tau")
    sym = ca.Function("f", [tau], [f.symbolic(tau)])
    for t in (0.1, 0.7, 1.2):
        for n in (-1, 0, 1, 3):
            expected = g(t) + n * np.array([0.0, -2 * np.pi])
            assert np.allclose(f(t + n * 1.5), expected, atol=1e-12)
            assert np.allclose(np.asarray(sym(t + n * 1.5)).ravel(), expected, atol=1e-12)
