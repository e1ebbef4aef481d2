"""The discrete periodic TV-LQR (sampled transitions, discrete Riccati recursion)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from laksa_ocp.ocp.tvlqr import LqrOptions, gains_for_folder, hamiltonian_bytes, load_gains, periodic_lqr
from laksa_ocp.ocp.tvlqr_discrete import (
    discrete_multipliers,
    interval_transitions,
    periodic_discrete_riccati,
    radau_matrix,
)
from tests.integration.test_compiled_path import _oscillator_orbit


def _constant(M: np.ndarray) -> np.ndarray:
    """Column-major monomial coefficients (degree 0) of a constant matrix."""
    return M.T.reshape(-1, 1)


def test_radau_matrix_is_radau_iia():
    """Row sums are the nodes and the last row the quadrature weights of Radau IIA
    (Hairer and Wanner, table 5.6): exact rational numbers, so 1e-14 is rounding."""
    a = radau_matrix()
    s6 = np.sqrt(6)
    np.testing.assert_allclose(a.sum(axis=1), [(4 - s6) / 10, (4 + s6) / 10, 1.0], atol=1e-14)
    np.testing.assert_allclose(a[-1], [(16 - s6) / 36, (16 + s6) / 36, 1 / 9], atol=1e-14)


def test_transitions_of_a_constant_system_are_its_exponential():
    """For constant ``A``, ``B`` the zero-order-hold transition is the exponential of
    ``[[A, B], [0, 0]] h``; Radau IIA is of order 5, so eight steps of 0.125 on a system
    of unit rates are within 1e-7 and halving the step divides the error by about 32
    (20...45 allows for the higher-order terms)."""
    A = np.array([[0.0, 1.0], [-2.0, -0.3]])
    B = np.array([[0.0], [1.0]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2:] = A, B
    E = scipy.linalg.expm(aug)
    errors = []
    for m in (8, 16):
        Phi, Gamma = interval_transitions(_constant(A), _constant(B), 1.0, np.array([0.0, 1.0]), m)
        errors.append(max(np.max(np.abs(Phi[0] - E[:2, :2])), np.max(np.abs(Gamma[0] - E[:2, 2:]))))
    assert errors[0] < 1e-7
    assert 20 < errors[0] / errors[1] < 45


def test_stiff_mode_is_damped_not_amplified():
    """An eigenvalue of -1e6 over a step of 1 (the stiff tether modes): Radau IIA is
    L-stable, so its factor is below 1e-3 (the exponential's is 0) and finite, where
    an explicit or Magnus exponential of the backward Hamiltonian would overflow."""
    A = np.diag([-1e6, -1.0])
    B = np.array([[1.0], [1.0]])
    Phi, Gamma = interval_transitions(_constant(A), _constant(B), 1.0, np.array([0.0, 1.0]), 1)
    assert np.all(np.isfinite(Phi)) and abs(Phi[0, 0, 0]) < 1e-3
    # the slow mode: exp(-1) to the fifth-order error of one step (~1e-4)
    assert Phi[0, 1, 1] == pytest.approx(np.exp(-1.0), abs=1e-4)
    # the stiff mode's input response settles at -B/A = 1e-6
    assert Gamma[0, 0, 0] == pytest.approx(1e-6, rel=1e-2)


def test_periodic_recursion_of_a_constant_system_is_the_discrete_are():
    """On a time-invariant unstable system sampled 4 times per 'period' the periodic
    recursion converges to the stationary discrete algebraic Riccati solution, and the
    sampled closed loop is stable (1e-8: the recursion's own convergence tolerance)."""
    A = np.array([[0.2, 1.0], [0.5, -0.1]])  # one unstable eigenvalue
    B = np.array([[0.0], [1.0]])
    h = 0.25
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[:2, 2:] = A * h, B * h
    E = scipy.linalg.expm(aug)
    Phi = np.tile(E[:2, :2], (1, 4, 1, 1))
    Gamma = np.tile(E[:2, 2:], (1, 4, 1, 1))
    Q, R = np.diag([1.0, 0.5]), np.array([[0.1]])
    P, Kd, history, periods = periodic_discrete_riccati(Phi, Gamma, np.full((1, 4), h), Q, R, 1e-12, 400)
    assert history[-1] <= 1e-12 and periods < 400
    Pinf = scipy.linalg.solve_discrete_are(E[:2, :2], E[:2, 2:], Q * h, R * h)
    np.testing.assert_allclose(P[0, 0], Pinf, rtol=1e-8)
    mult = discrete_multipliers(Phi, Gamma, Kd)
    assert np.max(np.abs(mult)) < 1.0


SCALES = {"state_scales": {"x": 1.0, "x_dot": 1.0}, "decision_scales": {"push": 1.0}}


def test_discrete_gains_tend_to_the_continuous_ones():
    """The discrete method's P tends to the continuous periodic Riccati solution at
    first order in the sample interval: from h = 1/3 to h = 1/12 (closed-loop rates
    about sqrt(q/r) = 10, so h = 1/3 is coarse: the gains differ by a factor 2 to 4)
    the error falls by more than 2.5 (4 at first order, less the higher-order terms);
    at h = 1/12 (rate times h still 0.8) P is within 20 % and the gains within 60 %
    (compared at the interval starts, which are gain samples); the sampled closed loop
    is stable at both."""
    orbit = _oscillator_orbit()
    taus = orbit.starts
    errors = []
    for samples in (4, 13):
        cont = periodic_lqr(orbit, LqrOptions(**SCALES, samples=samples, method="hamiltonian"))
        disc = periodic_lqr(orbit, LqrOptions(**SCALES, samples=samples, method="discrete"))
        assert cont.method == "hamiltonian" and disc.method == "discrete" and disc.converged
        assert np.max(np.abs(disc.discrete_multipliers)) < 1.0
        kc = np.array([cont.matrix(t) for t in taus])
        kd = np.array([disc.matrix(t) for t in taus])
        errors.append(
            (
                np.linalg.norm(disc.P0 - cont.P0) / np.linalg.norm(cont.P0),
                np.max(np.abs(kd - kc)) / np.max(np.abs(kc)),
            )
        )
    assert errors[0][0] / errors[1][0] > 2.5 and errors[0][1] / errors[1][1] > 2.5
    assert errors[1][0] < 0.2 and errors[1][1] < 0.6


def test_auto_takes_the_discrete_method_above_the_memory_limit(monkeypatch):
    """``auto`` picks by the Hamiltonian method's memory estimate."""
    import laksa_ocp.ocp.tvlqr as tv

    orbit = _oscillator_orbit()
    opts = LqrOptions(**SCALES)
    assert hamiltonian_bytes(80, 112, opts) > 10 * 1024**3  # the KiteElastic orbit: over 10 GB
    assert periodic_lqr(orbit, opts).method == "hamiltonian"
    monkeypatch.setattr(tv, "HAMILTONIAN_MEMORY_LIMIT", 1)
    assert periodic_lqr(orbit, opts).method == "discrete"
    with pytest.raises(ValueError, match="method"):
        LqrOptions(method="exact")


def test_discrete_gains_saved_and_read_back(tmp_path):
    orbit = _oscillator_orbit()
    opts = LqrOptions(**SCALES, method="discrete")
    built, loaded = gains_for_folder(tmp_path, orbit, opts)
    assert not loaded
    again = load_gains(tmp_path, orbit, opts)
    assert again is not None and again.method == "discrete"
    np.testing.assert_array_equal(again.discrete_multipliers, built.discrete_multipliers)
    np.testing.assert_array_equal(again.matrix(1.3), built.matrix(1.3))
