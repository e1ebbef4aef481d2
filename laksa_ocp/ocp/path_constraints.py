"""Path constraints: bounds on states and decisions (bounds of the NLP variables) and
on model outputs (constraints at every collocation point, built with the dynamics)."""

from __future__ import annotations

import numpy as np

from ..model import Model
from .protocols import CollocationNlp
from .spec import Bound


def output_bounds(bounds: tuple[Bound, ...], model: Model) -> list[Bound]:
    """The bounds on model outputs (the others bound NLP variables)."""
    return [b for b in bounds if b.name in model.output_names]


def output_bound_labels(bounds: list[Bound]) -> list[str]:
    """``name`` or ``name[component]`` of each output bound."""
    return [f"{b.name}{'' if b.component is None else f'[{b.component}]'}" for b in bounds]


def variable_bounds(tr: CollocationNlp) -> tuple[np.ndarray, np.ndarray]:
    spec = tr.spec
    lbw, ubw = np.full(tr.n_w, -np.inf), np.full(tr.n_w, np.inf)
    if tr.T_index is not None:
        lbw[0] = spec.horizon.lower / tr.time_scale
        ubw[0] = spec.horizon.upper / tr.time_scale
    state_lo = np.full(tr.nx, -np.inf)
    state_hi = np.full(tr.nx, np.inf)
    v_lo, v_hi = np.full(tr.nv, -np.inf), np.full(tr.nv, np.inf)
    for b in spec.bounds:
        if b.name in tr.state_names:
            i, s = tr.state_names.index(b.name), tr.si(tr.state_quantity(b.name))
            state_lo[i], state_hi[i] = b.lower / s, b.upper / s
        elif b.name in tr.decision_names:
            i, s = tr.decision_names.index(b.name), tr.si(tr.chains.quantity(b.name))
            v_lo[i], v_hi[i] = b.lower / s, b.upper / s
    for k in range(tr.N):
        for j in range(tr.d + 1):
            lbw[tr.X_index[k][:, j]] = state_lo
            ubw[tr.X_index[k][:, j]] = state_hi
        lbw[tr.V_index[k]] = v_lo
        ubw[tr.V_index[k]] = v_hi
    lbw[tr.XN_index] = state_lo
    ubw[tr.XN_index] = state_hi
    return lbw, ubw


# -- packing -------------------------------------------------------------------
