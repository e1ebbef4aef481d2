"""Standard deviations, correlations and identifiability from the sensitivity matrix.

With ``S = d r / d(xi, y_0)`` (weighted residuals, so ``S' S`` is the Fisher information
for the stated noise), the initial state is a nuisance: its columns are projected out,
``S_p = (I - P_y0) S_xi``, so the parameter covariance ``(S_p' S_p)^-1`` accounts for what
the initial state can mimic. The columns of ``S_p`` are then scaled to relative changes
of the parameters (``d theta / |theta|``); its singular values ``s_i`` say how well each
combination ``v_i`` of relative changes is determined (one standard deviation: ``1/s_i``).
A combination whose relative standard deviation exceeds a threshold, or whose singular
value is numerically zero, is unidentifiable from these data, and is reported by name.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Direction:
    """One combination of relative parameter changes and how well the data fix it.

    Attributes
    ----------
    singular_value
        Singular value of the relatively scaled, initial-state-reduced sensitivity.
    relative_std
        ``1 / singular_value``: one standard deviation of the combination (``inf`` when
        the singular value is numerically zero).
    weights
        Unit vector over the free parameters (relative changes ``d theta_j / |theta_j|``).
    identifiable
        Whether ``relative_std`` is within the threshold.
    """

    singular_value: float
    relative_std: float
    weights: np.ndarray
    identifiable: bool

    def combination(self, names: Sequence[str], smallest: float = 0.1) -> str:
        """The direction as text, e.g. ``"0.75 dCnbeta/Cnbeta - 0.66 dCndelta_t/Cndelta_t"``
        (terms with ``|weight| >= smallest``, largest first; sign fixed so the first is +)."""
        w = self.weights * np.sign(self.weights[np.argmax(np.abs(self.weights))])
        order = [j for j in np.argsort(-np.abs(w)) if abs(w[j]) >= smallest]
        parts = []
        for n, j in enumerate(order):
            short = names[j].split(".")[-1]
            term = f"{abs(w[j]):.2f} d{short}/{short}"
            parts.append(term if n == 0 else ("+ " if w[j] > 0 else "- ") + term)
        return " ".join(parts)


@dataclass(frozen=True)
class Uncertainty:
    """Covariance, standard deviations, correlations and identifiability of the estimate.

    Attributes
    ----------
    covariance
        Of the free parameters (SI); ``inf`` on the diagonal of unidentifiable ones.
    std
        Standard deviations (SI), ``inf`` where not determined at all.
    correlation
        Correlation matrix (``nan`` where a standard deviation is ``inf``).
    directions
        Every direction of relative change, best determined first.
    identifiable
        Per parameter: relative standard deviation within the threshold.
    threshold
        The relative standard deviation above which a combination counts as unidentifiable.
    initial_state_std
        Standard deviations of the initial state (the model's dimensionless state).
    """

    covariance: np.ndarray
    std: np.ndarray
    correlation: np.ndarray
    directions: list[Direction]
    identifiable: np.ndarray
    threshold: float
    initial_state_std: np.ndarray

    @property
    def singular_values(self) -> np.ndarray:
        return np.array([d.singular_value for d in self.directions])

    def unidentifiable_directions(self) -> list[Direction]:
        return [d for d in self.directions if not d.identifiable]


def uncertainty(
    S: np.ndarray,
    n_free: int,
    estimate: np.ndarray,
    scale: np.ndarray,
    *,
    threshold: float = 0.25,
    rank_tolerance: float = 1e-9,
) -> Uncertainty:
    """Uncertainty of the estimate from the residual sensitivity.

    Parameters
    ----------
    S
        ``d r / d(xi, y_0)``, columns: the ``n_free`` scaled parameters then the initial
        state.
    n_free
        Number of free parameters.
    estimate
        Estimated free parameters (SI).
    scale
        Scale of each parameter (``theta = scale * xi``); also the reference of the
        relative changes where the estimate is (numerically) zero.
    threshold
        Relative standard deviation above which a combination is unidentifiable.
    rank_tolerance
        Singular values below this fraction of the largest count as zero.
    """
    S_xi, S_y = S[:, :n_free], S[:, n_free:]
    # project out the initial state (rank-revealing: unobservable state directions drop out)
    Uy, sy, _ = np.linalg.svd(S_y, full_matrices=False)
    keep = sy > rank_tolerance * max(sy.max(initial=0.0), 1e-300)
    Q = Uy[:, keep]
    S_p = S_xi - Q @ (Q.T @ S_xi)
    ref = np.where(np.abs(estimate) > 1e-12 * np.abs(scale), np.abs(estimate), np.abs(scale))
    rel = S_p * (ref / scale)[None, :]  # d r / d(theta/|theta|)
    _, s, Vt = np.linalg.svd(rel, full_matrices=False)
    s_max = s.max(initial=0.0)
    zero = s <= rank_tolerance * max(s_max, 1e-300)
    inv = np.where(zero, np.inf, 1.0 / np.where(zero, 1.0, s))
    directions = [
        Direction(float(s[i]), float(inv[i]), Vt[i].copy(), bool(inv[i] <= threshold)) for i in range(s.size)
    ]
    # relative covariance V diag(1/s^2) V', infinite along zero singular values
    V = Vt.T
    finite = ~zero
    cov_rel = (V[:, finite] / s[finite] ** 2) @ V[:, finite].T
    touched = np.any(np.abs(V[:, zero]) > 1e-8, axis=1) if zero.any() else np.zeros(n_free, bool)
    std_rel = np.sqrt(np.clip(np.diag(cov_rel), 0.0, None))
    std_rel[touched] = np.inf
    cov = cov_rel * np.outer(ref, ref)
    cov[touched, :] = np.nan
    cov[:, touched] = np.nan
    cov[touched, touched] = np.inf
    std = std_rel * ref
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    corr[touched, :] = np.nan
    corr[:, touched] = np.nan
    np.fill_diagonal(corr, 1.0)
    identifiable = std_rel <= threshold
    # initial state: the full Fisher information, pseudo-inverse on its observable part
    F = S.T @ S
    ev, EV = np.linalg.eigh(F)
    ok = ev > rank_tolerance * max(ev.max(initial=0.0), 1e-300)
    cov_full = (EV[:, ok] / ev[ok]) @ EV[:, ok].T
    y_std = np.sqrt(np.clip(np.diag(cov_full)[n_free:], 0.0, None))
    y_unobs = np.any(np.abs(EV[n_free:, ~ok]) > 1e-8, axis=1) if (~ok).any() else np.zeros(S_y.shape[1], bool)
    y_std[y_unobs] = np.inf
    return Uncertainty(cov, std, corr, directions, identifiable, threshold, y_std)
