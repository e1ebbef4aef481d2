"""The layout of the collocation NLP's variable vector ``w``: where the horizon, the
node values of every interval and the decisions sit, and packing to and from a
:class:`Guess`.

``w = [T (free horizon only); X_0 (nx x (d+1), column-major); V_0; X_1; (V_1); ...; X_N]``
where intervals that share a control interval share one set of decisions.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .protocols import CollocationNlp


@dataclass
class Guess:
    """Initial guess: node values of the augmented state and the decisions.

    ``X`` has shape ``(N, nx, d + 1)``, ``XN`` ``(nx,)``, ``V`` ``(N, nv)``, ``T`` the
    horizon in tau units.
    """

    X: np.ndarray
    XN: np.ndarray
    V: np.ndarray
    T: float


def sparsity(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> ca.Sparsity:
    """``ca.Sparsity.triplet`` from integer arrays (passed as Python ints: CasADi converts
    NumPy integer scalars one by one, ten times slower on the large grids)."""
    return ca.Sparsity.triplet(n_rows, n_cols, np.asarray(rows).tolist(), np.asarray(cols).tolist())


@dataclass
class NlpLayout:
    """Index arrays of the NLP variables.

    Attributes
    ----------
    n_w
        Number of variables.
    T_index
        Index of the free horizon, ``None`` for a fixed one.
    X_index
        ``X_index[k, i, j]``: state ``i`` at node ``j`` of interval ``k``, shape ``(N, nx, d + 1)``.
    V_index
        ``V_index[k]``: the decisions of interval ``k``, shape ``(N, nv)``.
    XN_index
        The state at the end of the horizon.
    control_of
        Control interval of each interval.
    """

    n_w: int
    T_index: int | None
    X_index: np.ndarray
    V_index: np.ndarray
    XN_index: np.ndarray
    control_of: np.ndarray

    @classmethod
    def of(cls, N: int, nx: int, nv: int, d: int, free_T: bool, control_of: np.ndarray) -> NlpLayout:
        """The layout of a grid of ``N`` intervals of degree ``d``."""
        n_controls = int(control_of[-1]) + 1
        n_w = (1 if free_T else 0) + N * nx * (d + 1) + n_controls * nv + nx
        off = 1 if free_T else 0
        X_index = np.zeros((N, nx, d + 1), dtype=int)
        V_index = np.zeros((N, nv), dtype=int)
        for k in range(N):
            X_index[k] = off + np.arange(nx * (d + 1)).reshape(d + 1, nx).T  # column-major blocks
            off += nx * (d + 1)
            if k > 0 and control_of[k] == control_of[k - 1]:
                V_index[k] = V_index[k - 1]  # the same control interval
                continue
            V_index[k] = off + np.arange(nv)
            off += nv
        return cls(n_w, 0 if free_T else None, X_index, V_index, off + np.arange(nx), control_of)

    def symbols(self, w: ca.MX, nx: int, d: int) -> tuple[list[ca.MX], list[ca.MX], ca.MX]:
        """The node matrices (``nx x (d+1)``) and decisions of every interval, and the
        final state, as parts of the symbolic ``w``."""
        Xs = [
            ca.reshape(w[int(idx[0, 0]) : int(idx[0, 0]) + nx * (d + 1)], nx, d + 1) for idx in self.X_index
        ]
        Vs: list[ca.MX] = []
        for k, v in enumerate(self.V_index):
            if k > 0 and self.control_of[k] == self.control_of[k - 1]:
                Vs.append(Vs[-1])  # the same control interval: the same decisions
            else:
                start = int(self.X_index[k][0, 0]) + nx * (d + 1)
                Vs.append(w[start : start + len(v)])
        return Xs, Vs, w[int(self.XN_index[0]) : int(self.XN_index[0]) + nx]


def unpack_symbolic(tr: CollocationNlp, w: ca.MX) -> dict[str, ca.MX]:
    """Node matrices of a symbolic NLP vector: ``X`` (nx x N(d+1)), ``V`` (nv x N)."""
    Xs = [
        ca.reshape(
            w[int(tr.X_index[k][0, 0]) : int(tr.X_index[k][0, 0]) + tr.nx * (tr.d + 1)],
            tr.nx,
            tr.d + 1,
        )
        for k in range(tr.N)
    ]
    Vs = [
        w[int(tr.V_index[k][0]) : int(tr.V_index[k][0]) + tr.nv] if tr.nv else ca.MX(0, 1)
        for k in range(tr.N)
    ]
    return {"X": ca.horzcat(*Xs), "V": ca.horzcat(*Vs)}


def pack(tr: CollocationNlp, guess: Guess, clip: bool = True) -> np.ndarray:
    """The NLP vector of ``guess``, clipped to the variable bounds unless ``clip`` is
    false."""
    w = np.zeros(tr.n_w)
    if tr.T_index is not None:
        w[0] = guess.T
    for k in range(tr.N):
        w[tr.X_index[k]] = guess.X[k]
        w[tr.V_index[k]] = guess.V[k]
    w[tr.XN_index] = guess.XN
    return np.clip(w, tr.lbw, tr.ubw) if clip else w


def unpack(tr: CollocationNlp, w: np.ndarray) -> Guess:
    w = np.asarray(w, float).ravel()
    T = w[0] if tr.T_index is not None else tr.spec.horizon.fixed / tr.time_scale
    X = np.stack([w[tr.X_index[k]] for k in range(tr.N)])
    V = np.stack([w[tr.V_index[k]] for k in range(tr.N)]) if tr.nv else np.zeros((tr.N, 0))
    return Guess(X=X, XN=w[tr.XN_index], V=V, T=float(T))
