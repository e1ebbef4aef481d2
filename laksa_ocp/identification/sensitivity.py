"""Sensitivity of the weighted residuals to the free parameters and the initial state.

On the collocation grid the states follow from the initial state ``y_0`` and the
parameters through the constraints ``g(w) = 0``. Splitting ``w = (xi, y_0, z)`` with ``z``
the remaining state columns, ``dz/d(xi, y_0) = -G_z^{-1} [G_xi, G_y0]`` (one sparse LU of
the square ``G_z``), and the sensitivity of the residuals ``r`` is

    S = J_r[:, (xi, y_0)] + J_r[:, z] dz/d(xi, y_0),

the discrete counterpart of the forward sensitivities of a simulation. ``S' S`` is the
Fisher information of ``(xi, y_0)`` for the stated noise.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from .transcription import OutputErrorTranscription


def _scipy(M: ca.DM) -> sps.csc_matrix:
    sp = M.sparsity()
    return sps.csc_matrix(
        (np.asarray(M.nonzeros()), np.asarray(sp.row()), np.asarray(sp.colind())),
        shape=(M.size1(), M.size2()),
    )


def residual_sensitivity(tr: OutputErrorTranscription, w: np.ndarray) -> np.ndarray:
    """``S``: ``d r / d(xi, y_0)`` at ``w``, shape ``(n_r, nf + nx)`` (dense), rows of the
    observed samples only."""
    ws = ca.MX.sym("w", tr.n_w)
    fn = ca.Function("jacs", [ws], [tr.constraint_jacobian(ws), tr.residual_jacobian(ws)])
    Jg, Jr = (_scipy(ca.DM(a)) for a in fn(w))
    n_free = tr.nf + tr.nx
    G_free, G_z = Jg[:, :n_free], Jg[:, n_free:]
    lu = spla.splu(G_z.tocsc())
    dz = -lu.solve(G_free.toarray())
    Jr = Jr[: tr.n_data]
    S = Jr[:, :n_free].toarray() + Jr[:, n_free:] @ dz
    observed = tr.measured.weights.ravel() > 0  # sample by sample, as r
    return S[observed]
