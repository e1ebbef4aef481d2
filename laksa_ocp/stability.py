"""Linear stability from the exact AD Jacobian: state space, eigenvalues, modes."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np

from .model import Model
from .native import single_blas_thread
from .point_kernels import point_kernels
from .results import Mode

if TYPE_CHECKING:
    import control

#: matrix size above which the eigen-decomposition runs on one BLAS thread
_BLAS_SINGLE_ABOVE = 40


def jacobians(
    model: Model,
    tau: float,
    y: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    *,
    compiled: bool | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``A = dg/dy`` and ``B = dg/du`` at a point (dimensionless, exact AD), from the
    model's point kernels (built once, compiled as ``compiled`` or
    ``$LAKSA_OCP_COMPILE`` says; see :mod:`laksa_ocp.point_kernels`)."""
    return point_kernels(model, tau, compiled).dense_linearisation(y, u, p)


def state_space(model: Model, A: np.ndarray, B: np.ndarray) -> control.StateSpace:
    """Named ``control.StateSpace`` (dimensionless time; outputs = states)."""
    import control  # python-control (with scipy.signal) takes seconds to import: only when used

    n = model.n_states
    return control.ss(
        A,
        B,
        np.eye(n),
        np.zeros((n, B.shape[1])),
        states=model.state_names,
        inputs=model.control_names,
        outputs=model.state_names,
        name=model.name,
    )


def modes(
    A: np.ndarray, state_names: list[str], time_scale: float, n_dominant: int = 3
) -> tuple[np.ndarray, list[Mode]]:
    """Eigenvalues (sorted by real part, descending) and the modes table.

    The dominant states of a mode are those with the largest eigenvector components,
    with coordinate and rate of the same variable merged (weights sum to 1).
    """
    if A.shape[0] > _BLAS_SINGLE_ABOVE:
        # extra BLAS threads only spin on a loaded machine: the 10-kite KiteElastic
        # train's eigenvalues took 31 s on two busy cores with the default threads
        with single_blas_thread():
            lam, V = np.linalg.eig(A)
    else:  # too small for threads to matter (and to pay for finding the library)
        lam, V = np.linalg.eig(A)
    order = np.lexsort((-lam.imag, -lam.real))
    lam, V = lam[order], V[:, order]
    groups, firsts, later = _state_groups(tuple(state_names))
    W = np.abs(V) ** 2
    # each group's weight, its members' rows added in order (as a sum over axis 0 does)
    GW = W[firsts]  # (groups, modes)
    for group_index, rows in later:
        GW[group_index] += W[rows]
    totals = GW.sum(axis=0)
    GW = np.divide(GW, totals, out=GW.copy(), where=totals > 0)
    tops = np.argsort(-GW, axis=0, kind="stable")[:n_dominant]
    # plain Python numbers from here (the same values, without NumPy's per-item cost)
    weights, ranked = GW.T.tolist(), tops.T.tolist()
    out = []
    for lam_k, ls_k, gw, top in zip(lam.tolist(), (lam / time_scale).tolist(), weights, ranked, strict=True):
        ls = complex(ls_k)  # eig's values are real when every eigenvalue is
        mag = abs(ls)
        out.append(
            Mode(
                eigenvalue=complex(lam_k),
                eigenvalue_si=ls,
                frequency=float(mag),
                damping=float(-ls.real / mag) if mag > 0 else 0.0,
                time_constant=float(-1.0 / ls.real) if ls.real != 0 else float("inf"),
                dominant_states=[(groups[i], gw[i]) for i in top if gw[i] > 0.05],
            )
        )
    return lam, out


@functools.lru_cache(maxsize=64)
def _state_groups(
    state_names: tuple[str, ...],
) -> tuple[list[str], np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """The variables of ``state_names`` (a coordinate and its ``*_dot`` rate merged), the
    first state index of each, and for k = 1, 2, ... the groups with a (k+1)-th member
    and that member's state index."""
    base = [n[:-4] if n.endswith("_dot") else n for n in state_names]
    groups = list(dict.fromkeys(base))
    members: dict[str, list[int]] = {g: [] for g in groups}
    for i, b in enumerate(base):
        members[b].append(i)
    ordered = [members[g] for g in groups]
    firsts = np.array([m[0] for m in ordered], dtype=int)
    later = []
    for k in range(1, max(len(m) for m in ordered)):
        which = [g for g, m in enumerate(ordered) if len(m) > k]
        later.append((np.array(which, dtype=int), np.array([ordered[g][k] for g in which], dtype=int)))
    return groups, firsts, later
