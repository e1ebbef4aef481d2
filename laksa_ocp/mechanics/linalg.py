"""Symbolic linear solves for mass matrices.

The mass matrices of the Lagrangian systems are symmetric positive definite but badly
scaled (a kite's attitude inertia next to the swing of its lines: entries of order 1 and
1e-4 or 1e-5). CasADi's generic symbolic ``solve`` loses two to three digits on them; a
Jacobi-scaled Cholesky factorisation, unrolled in SX, keeps round-off at the level of a
numeric LU.
"""

from __future__ import annotations

import casadi as ca


def spd_solve(M: ca.SX, F: ca.SX) -> ca.SX:
    """Solve ``M x = F`` for a symmetric positive definite ``M`` symbolically.

    Jacobi-scaled Cholesky (``S M S = L L^T`` with ``S = diag(M)**-1/2``), unrolled in SX.
    Cholesky is backward stable for SPD matrices without pivoting, and the scaling removes
    the disparity between small and large inertias.

    Parameters
    ----------
    M
        Symmetric positive definite matrix (``n x n``, SX).
    F
        Right-hand side (``n`` rows).
    """
    n = M.shape[0]
    s = [1 / ca.sqrt(M[i, i]) for i in range(n)]
    A = [[M[i, j] * s[i] * s[j] for j in range(n)] for i in range(n)]
    b = [F[i] * s[i] for i in range(n)]
    L = [[ca.SX(0)] * n for _ in range(n)]
    for j in range(n):
        diag = A[j][j] - sum((L[j][k] ** 2 for k in range(j)), ca.SX(0))
        L[j][j] = ca.sqrt(diag)
        for i in range(j + 1, n):
            L[i][j] = (A[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) / L[j][j]
    z = [ca.SX(0)] * n
    for i in range(n):
        z[i] = (b[i] - sum((L[i][k] * z[k] for k in range(i)), ca.SX(0))) / L[i][i]
    x = [ca.SX(0)] * n
    for i in range(n - 1, -1, -1):
        x[i] = (z[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))) / L[i][i]
    return ca.vertcat(*[x[i] * s[i] for i in range(n)])
