"""Periodic TV-LQR from the sampled system's transition matrices (large, stiff orbits).

The Hamiltonian method of :mod:`laksa_ocp.ocp.tvlqr` carries ``2n x 2n`` exponentials of
every Magnus substep of every gain sample interval at once: for the 112-state KiteElastic
orbit on 80 intervals at 64 substeps that is ``80 * 3 * 64 * 3`` matrices of ``224 x 224``
for ``H`` alone (18 GB), and the backward exponentials of the stiff tether modes
overflow. This module designs the same feedback on the gain sample grid instead:

1. Over every gain sample interval ``[s_i, s_i+1]`` of every collocation interval, the
   transition of the linearised flown system ``dx = A(tau) x + B(tau) v`` with the
   decision held (as it is in the collocation) gives ``x_i+1 = Phi_i x_i + Gamma_i v_i``.
   ``Phi``, ``Gamma`` come from ``m`` steps of three-stage Radau IIA (order 5, L-stable,
   so the stiff tether modes are damped as they are in the plant, never amplified) on
   the interpolated ``A``, ``B`` of the Hamiltonian method; ``m`` is doubled until two
   levels agree to ``rtol`` (Richardson, fifth order). Only one ``n x n`` and one
   ``n x n_v`` matrix per sample interval is kept: memory ``O(N samples n^2)``.
2. The periodic discrete Riccati recursion with the sampled weights ``Q h_i``,
   ``R h_i`` (``h_i`` the sample interval's length)

       P_i = Q h_i + Phi' P_i+1 Phi - Phi' P_i+1 Gamma (R h_i + Gamma' P_i+1 Gamma)^-1 Gamma' P_i+1 Phi

   is swept backward from ``P = Q`` at ``tau = T`` period after period until ``P(0)``
   is periodic to ``tol``; it converges to the stabilising periodic solution of the
   sampled system (the Riccati recursion is a contraction there, with no exponential
   of the stiff modes' growth backward in time).
3. The gains at the samples are ``K = R^-1 B' P`` as in the continuous method, so the
   feedback acts continuously, interpolated per interval; ``P`` tends to the continuous
   periodic Riccati solution as the sample intervals shrink (first order in ``h_i``).

The discrete closed-loop multipliers (eigenvalues of the product of ``Phi - Gamma K_d``
over one period, ``K_d`` the sampled system's own gain) are returned as a check of the
design; the multipliers of the law as flown come from the Floquet analysis of the
closed loop.
"""

from __future__ import annotations

import numpy as np

from .scheme import lagrange_basis

#: collocation points of three-stage Radau IIA on [0, 1]
_RADAU_C = np.array([(4 - np.sqrt(6)) / 10, (4 + np.sqrt(6)) / 10, 1.0])


def radau_matrix(c: np.ndarray = _RADAU_C) -> np.ndarray:
    """Butcher matrix ``a[i, j] = integral from 0 to c_i of l_j`` of the collocation
    method on the points ``c`` (``l_j`` the Lagrange basis on them)."""
    a = np.zeros((len(c), len(c)))
    for j in range(len(c)):
        prim = np.polyint(lagrange_basis(c, j))
        a[:, j] = prim(c) - prim(0.0)
    return a


def polynomial_values(C: np.ndarray, s: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Matrices ``(N, len(s), rows, cols)`` from column-major monomial coefficients
    ``C`` ``(N, rows * cols, q1)`` at the local times ``s``."""
    powers = s[:, None] ** np.arange(C.shape[2])[None, :]
    vals = np.einsum("keq,mq->kme", C, powers)
    return vals.reshape(C.shape[0], len(s), cols, rows).transpose(0, 1, 3, 2)


def interval_transitions(
    Ac: np.ndarray, Bc: np.ndarray, length: float, edges: np.ndarray, m: int
) -> tuple[np.ndarray, np.ndarray]:
    """Transitions ``Phi`` ``(S, n, n)`` and input maps ``Gamma`` ``(S, n, n_v)`` over
    the ``S = len(edges) - 1`` sample intervals of one collocation interval of length
    ``length`` (tau), each by ``m`` Radau IIA steps of the linear system whose ``A`` and
    ``B`` have the column-major monomial coefficients ``Ac`` ``(n*n, q1)`` and ``Bc``
    ``(n*n_v, q1)`` in the local time ``s`` in ``[0, 1]``."""
    n = int(round(np.sqrt(Ac.shape[0])))
    nv = Bc.shape[0] // n
    a = radau_matrix()
    d = len(a)
    S = len(edges) - 1
    fine = np.concatenate(
        [np.linspace(lo, hi, m + 1)[:-1] for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
    )
    widths = np.repeat(np.diff(edges) / m, m)  # local widths of the S * m steps
    stages = (fine[:, None] + widths[:, None] * _RADAU_C[None, :]).ravel()
    A = polynomial_values(Ac[None], stages, n, n)[0].reshape(S * m, d, n, n)
    B = polynomial_values(Bc[None], stages, n, nv)[0].reshape(S * m, d, n, nv)
    h = length * widths  # step lengths in tau
    # stage equations X_i = x0 + h sum_j a_ij (A_j X_j + B_j v), solved for [x0, v] -> X
    M = np.zeros((S * m, d * n, d * n))
    rhs = np.zeros((S * m, d * n, n + nv))
    eye = np.eye(n)
    for i in range(d):
        M[:, i * n : (i + 1) * n, i * n : (i + 1) * n] += eye
        rhs[:, i * n : (i + 1) * n, :n] = eye
        for j in range(d):
            M[:, i * n : (i + 1) * n, j * n : (j + 1) * n] -= (h * a[i, j])[:, None, None] * A[:, j]
            rhs[:, i * n : (i + 1) * n, n:] += (h * a[i, j])[:, None, None] * B[:, j]
    step = np.linalg.solve(M, rhs)[:, (d - 1) * n :, :]  # stiffly accurate: x1 = X_d
    step = step.reshape(S, m, n, n + nv)
    Phi = np.empty((S, n, n))
    Gamma = np.empty((S, n, nv))
    for s in range(S):
        F, G = eye.copy(), np.zeros((n, nv))
        for j in range(m):
            Fj, Gj = step[s, j, :, :n], step[s, j, :, n:]
            F, G = Fj @ F, Fj @ G + Gj
        Phi[s], Gamma[s] = F, G
    return Phi, Gamma


def sampled_transitions(
    Ac: np.ndarray,
    Bc: np.ndarray,
    lengths: np.ndarray,
    s_out: np.ndarray,
    rtol: float,
    max_steps: int,
) -> tuple[np.ndarray, np.ndarray, float, int]:
    """``Phi`` ``(N, S, n, n)``, ``Gamma`` ``(N, S, n, n_v)`` of every sample interval of
    every collocation interval, the Radau steps per sample interval doubled (from 1)
    until two levels agree to ``rtol`` (or ``max_steps`` is reached). Returns them with
    the Richardson estimate of their relative error and the steps used."""
    N = Ac.shape[0]
    Phi = Gamma = None
    err, m = np.inf, 1
    while True:
        pairs = [interval_transitions(Ac[k], Bc[k], float(lengths[k]), s_out, m) for k in range(N)]
        P_new = np.stack([p[0] for p in pairs])
        G_new = np.stack([p[1] for p in pairs])
        if Phi is not None:
            scale = max(np.max(np.abs(P_new)), np.max(np.abs(G_new)), 1e-300)
            change = max(np.max(np.abs(P_new - Phi)), np.max(np.abs(G_new - Gamma))) / scale
            err = change / 31.0  # fifth order
        Phi, Gamma = P_new, G_new
        if err <= rtol or 2 * m > max_steps:
            return Phi, Gamma, float(err), m
        m *= 2


def discrete_riccati_step(
    P: np.ndarray, Phi: np.ndarray, Gamma: np.ndarray, Qd: np.ndarray, Rd: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """One backward step of the discrete Riccati recursion: ``P_i`` from ``P_i+1`` and
    the sampled system's gain ``K_d = (Rd + Gamma' P Gamma)^-1 Gamma' P Phi``."""
    PG = P @ Gamma
    Kd = np.linalg.solve(Rd + Gamma.T @ PG, PG.T @ Phi)
    Acl = Phi - Gamma @ Kd
    # Joseph form: symmetric positive semi-definite by construction
    Pn = Qd + Acl.T @ P @ Acl + Kd.T @ Rd @ Kd
    return (Pn + Pn.T) / 2, Kd


def periodic_discrete_riccati(
    Phi: np.ndarray,
    Gamma: np.ndarray,
    widths: np.ndarray,
    Q: np.ndarray,
    R: np.ndarray,
    tol: float,
    max_periods: int,
) -> tuple[np.ndarray, np.ndarray, list[float], int]:
    """Periodic solution of the discrete Riccati recursion on the sample grid.

    Parameters
    ----------
    Phi, Gamma
        ``(N, S, n, n)`` and ``(N, S, n, n_v)`` from :func:`sampled_transitions`.
    widths
        ``(N, S)`` lengths in tau of the sample intervals (the weights are ``Q h``,
        ``R h``).
    Q, R
        Continuous weights.
    tol, max_periods
        Relative change of ``P(0)`` over one period that counts as periodic, and the
        most periods swept.

    Returns
    -------
    tuple
        ``P`` at the samples ``(N, S + 1, n, n)`` (the last of each interval is the
        first of the next), the sampled system's gains ``(N, S, n_v, n)``, the relative
        change of ``P(0)`` after each period from the second on, and the periods swept.
    """
    N, S, n = Phi.shape[0], Phi.shape[1], Phi.shape[2]
    nv = Gamma.shape[3]
    P = Q.copy()
    samples = np.zeros((N, S + 1, n, n))
    gains = np.zeros((N, S, nv, n))
    history: list[float] = []
    prev = None
    periods = 0
    while periods < max_periods:
        periods += 1
        for k in range(N - 1, -1, -1):
            samples[k, S] = P
            for i in range(S - 1, -1, -1):
                h = float(widths[k, i])
                P, gains[k, i] = discrete_riccati_step(P, Phi[k, i], Gamma[k, i], Q * h, R * h)
                samples[k, i] = P
        if prev is not None:
            history.append(float(np.linalg.norm(P - prev) / max(np.linalg.norm(P), 1e-300)))
            if history[-1] <= tol:
                break
        prev = P.copy()
    return samples, gains, history, periods


def discrete_multipliers(Phi: np.ndarray, Gamma: np.ndarray, gains: np.ndarray) -> np.ndarray:
    """Eigenvalues of the sampled closed loop's monodromy ``prod (Phi - Gamma K_d)`` over
    one period, largest modulus first."""
    N, S, n = Phi.shape[0], Phi.shape[1], Phi.shape[2]
    M = np.eye(n)
    for k in range(N):
        for i in range(S):
            M = (Phi[k, i] - Gamma[k, i] @ gains[k, i]) @ M
    ev = np.linalg.eigvals(M)
    return ev[np.argsort(-np.abs(ev))]
