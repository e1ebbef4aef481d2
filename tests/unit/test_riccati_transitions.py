"""The Hamiltonian transitions of the periodic TV-LQR (laksa_ocp.ocp.tvlqr) against a
tight numerical integration of the same linear ODE."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from laksa_ocp.ocp import tvlqr


def test_magnus_transitions_match_an_accurate_integration():
    """Random cubic A(s), B(s) on two intervals of different lengths; every backward
    transition over a gain sample interval against RK45 at 1e-12 tolerances. Sixth
    order: 8 substeps bring the error to ~1e-10 here (tolerance 1e-8)."""
    rng = np.random.default_rng(11)
    n, nv, q1, N = 3, 2, 4, 2
    Ac = rng.standard_normal((N, n * n, q1))
    Bc = rng.standard_normal((N, n * nv, q1))
    lengths = np.array([0.7, 1.3])
    Q, Rinv = np.diag([1.0, 2.0, 0.5]), np.diag([2.0, 0.5])
    s_out = np.linspace(0.0, 1.0, 4)
    E = tvlqr._hamiltonian_transitions((Ac, Bc), lengths, Q, Rinv, s_out, 8)
    assert E.shape == (N, 3, 8, 2 * n, 2 * n)
    Psi = E[:, :, 0]
    for j in range(1, 8):
        Psi = Psi @ E[:, :, j]  # over the sample interval: substep 0 applied last

    def H(k, s):
        A = tvlqr.polynomial_values(Ac[k : k + 1], np.array([s]), n, n)[0, 0]
        B = tvlqr.polynomial_values(Bc[k : k + 1], np.array([s]), n, nv)[0, 0]
        return np.block([[A, -B @ Rinv @ B.T], [-Q, -A.T]])

    for k in range(N):
        for i in range(3):
            a, b = s_out[i], s_out[i + 1]

            # d/dtau Phi = H Phi, tau = h s; integrated from s = b back to s = a
            def rhs(s, y, k=k):
                return (lengths[k] * H(k, s) @ y.reshape(2 * n, 2 * n)).ravel()

            sol = solve_ivp(rhs, (b, a), np.eye(2 * n).ravel(), rtol=1e-12, atol=1e-12)
            exact = sol.y[:, -1].reshape(2 * n, 2 * n)
            err = np.linalg.norm(Psi[k, i] - exact) / np.linalg.norm(exact)
            assert err < 1e-8, (k, i, err)


def test_riccati_step_is_the_ratio_of_the_transported_pair():
    """P(a) = Y X^-1 with [X; Y] = Psi [I; P(b)], symmetrised."""
    rng = np.random.default_rng(2)
    n = 3
    Psi = np.eye(2 * n) + 0.1 * rng.standard_normal((2 * n, 2 * n))
    Pb = np.eye(n) * 2.0
    X, Y = Psi[:n, :n] + Psi[:n, n:] @ Pb, Psi[n:, :n] + Psi[n:, n:] @ Pb
    expected = Y @ np.linalg.inv(X)
    got = tvlqr._riccati_step(Psi, Pb, n)
    np.testing.assert_allclose(got, (expected + expected.T) / 2, rtol=1e-12, atol=1e-12)


def test_an_overflowing_substep_is_non_finite_not_a_warning():
    """A coarse substep whose exponential overflows (a fast mode over a long interval,
    here A = -1000 I over tau = 1: e^1000 backward) gives non-finite transitions, which
    the substep refinement counts as not converged, and no RuntimeWarning (which the
    test run turns into an error); a finer level of the same dynamics stays finite."""
    n, nv, q1 = 2, 1, 4
    Ac = np.zeros((1, n * n, q1))
    Ac[0, [0, 3], 0] = -1000.0
    Bc = np.zeros((1, n * nv, q1))
    Q, Rinv = np.eye(n), np.eye(nv)
    s_out = np.linspace(0.0, 1.0, 2)
    coarse = tvlqr._hamiltonian_transitions((Ac, Bc), np.array([1.0]), Q, Rinv, s_out, 1)
    assert not np.all(np.isfinite(coarse))
    fine = tvlqr._hamiltonian_transitions((Ac, Bc), np.array([1.0]), Q, Rinv, s_out, 64)
    assert np.all(np.isfinite(fine))
