"""Pieces shared by the rigid-kite models: energies and a pair of inextensible lines."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from laksa_ocp.dynamics.rigid_kite import energy_outputs, line_pair, rigid_kite_energies


def _value(x) -> np.ndarray:
    return np.asarray(ca.evalf(x), float).ravel()


@pytest.mark.parametrize("anchor", [None, ca.DM([0.5, -0.2, 0.1])])
def test_line_pair_balances_the_load_along_the_lines(anchor):
    """Two lines from points ``+``/``-`` to the anchor: their forces add up to the load
    (it lies in the lines' plane), each along its line, with moments ``(r - r_G) x F``
    and lengths ``|anchor - r|``; 1e-12: a few roundings of order-one numbers."""
    a = np.zeros(3) if anchor is None else _value(anchor)
    r_p, r_m = np.array([0.3, 1.0, -10.0]), np.array([0.2, -0.8, -9.5])
    r_G = np.array([0.0, 0.1, -9.9])
    u_p, u_m = (a - r_p) / np.linalg.norm(a - r_p), (a - r_m) / np.linalg.norm(a - r_m)
    load = 2.0 * u_p + 3.0 * u_m
    lines = line_pair(ca.DM(r_p), ca.DM(r_m), ca.DM(r_G), ca.DM(load), anchor=anchor)
    assert _value(lines.tension_plus)[0] == pytest.approx(2.0, abs=1e-12)
    assert _value(lines.tension_minus)[0] == pytest.approx(3.0, abs=1e-12)
    np.testing.assert_allclose(_value(lines.force_plus) + _value(lines.force_minus), load, atol=1e-12)
    np.testing.assert_allclose(_value(lines.force_plus), 2.0 * u_p, atol=1e-12)
    np.testing.assert_allclose(_value(lines.moment_minus), np.cross(r_m - r_G, 3.0 * u_m), atol=1e-12)
    assert _value(lines.length_plus)[0] == pytest.approx(np.linalg.norm(a - r_p), rel=1e-15)


def test_energies_of_a_rigid_kite():
    """``T = |v|^2/2 + omega . iota omega / 2`` and ``U = -z`` (z down), in m g L."""
    iota = ca.DM(np.diag([1.0, 2.0, 3.0]))
    T, U = rigid_kite_energies(ca.DM([1.0, 2.0, 0.0]), ca.DM([1.0, 0.0, 1.0]), iota, ca.DM([0.0, 0.0, -5.0]))
    assert _value(T)[0] == pytest.approx(0.5 * 5.0 + 0.5 * 4.0, rel=1e-15)
    assert _value(U)[0] == 5.0
    assert [o[0] for o in energy_outputs(T, U)] == ["kinetic_energy", "potential_energy"]
