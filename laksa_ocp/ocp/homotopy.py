"""The homotopy of the cost: ``s J + (1 - s) rho |X - X_ref|^2`` over the state nodes.

``s = 1`` is the problem as declared; ``s = 0`` tracks the reference (the packed guess)
subject to the dynamics and every constraint. ``(s, rho, X_ref)`` are the NLP parameters,
so one solver serves every stage.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .protocols import CollocationNlp


def tracked_indices(tr: CollocationNlp) -> np.ndarray:
    """Indices of the state nodes of every interval (tracked in the homotopy)."""
    return np.sort(np.concatenate([tr.X_index[k].ravel() for k in range(tr.N)]))


def homotopy_parameters(
    tr: CollocationNlp, s: float = 1.0, rho: float = 0.0, reference: np.ndarray | None = None
) -> np.ndarray:
    """NLP parameter vector of the homotopy ``s * J + (1 - s) * rho * |X - X_ref|^2``.

    ``s = 1`` is the problem as declared; ``s = 0`` tracks ``reference`` (the
    packed guess) subject to the dynamics and every constraint.
    """
    ref = np.zeros(tr.n_w) if reference is None else np.asarray(reference, float)
    return np.concatenate([[s, rho], ref])


def homotopy_cost(tr: CollocationNlp, w: ca.MX, J: ca.MX) -> tuple[ca.MX, ca.MX]:
    """The cost of stage ``s`` and the parameter symbol ``P = [s, rho, w_ref]``."""
    P = ca.MX.sym("P", 2 + tr.n_w)
    s_h, rho = P[0], P[1]
    w_ref = P[2:]
    node_idx = tracked_indices(tr)
    dev = w[node_idx.tolist()] - w_ref[node_idx.tolist()]
    return s_h * J + (1 - s_h) * rho * ca.sumsqr(dev), P
