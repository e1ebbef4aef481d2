"""The objective: the terms' horizon averages by quadrature, combined and weighted."""

from __future__ import annotations

import casadi as ca

from .protocols import CollocationNlp


def term_weights(tr: CollocationNlp) -> list[float]:
    """Signed weight of each term (``sense = "max"`` enters with a minus sign)."""
    return [t.weight * (-1 if t.sense == "max" else 1) for t in tr.spec.objective]


def objective(tr: CollocationNlp, quad: ca.MX, T: ca.MX) -> tuple[ca.MX, list[ca.MX]]:
    """The cost ``J`` and each term's value in SI, from the quadratures ``quad`` of the
    integrands (one column per interval) and the horizon ``T`` (tau)."""
    means = quad @ ca.DM(tr.fractions) if tr.n_terms else ca.MX(0, 1)
    T_si = T * tr.time_scale
    J = 0
    values = []
    for w, impl, i in zip(term_weights(tr), tr.terms, range(tr.n_terms), strict=True):
        val = impl.combine(means[i], T_si)
        values.append(val)
        J = J + w * val
    return J, values
