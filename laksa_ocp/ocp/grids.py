"""Time grids of a transcription: interval starts, node times, interval boundaries."""

from __future__ import annotations

import numpy as np

from .protocols import CollocationNlp


def interval_starts(fractions: np.ndarray) -> np.ndarray:
    """Start of each interval as a fraction of the horizon."""
    return np.concatenate([[0.0], np.cumsum(fractions)[:-1]])


def boundary_index(tr: CollocationNlp, fraction: float) -> int:
    """Index ``k`` of the interval boundary nearest ``fraction`` of the horizon
    (``0``: the start, ``N``: the end)."""
    if tr.spec.collocation.grid is None:
        return int(round(fraction * tr.N))
    edges = np.concatenate([[0.0], np.cumsum(tr.fractions)])
    return int(np.argmin(np.abs(edges - fraction)))


def node_times(tr: CollocationNlp, T: float) -> np.ndarray:
    """Dimensionless times of every node, shape ``(N, d + 1)``."""
    starts = T * interval_starts(tr.fractions)
    return starts[:, None] + T * tr.fractions[:, None] * tr.scheme.points[None, :]
