"""Elastic lines: spring-damper tension with LAKSA's slack rule.

The dimensionless tension of a line of relative elongation ``eps`` is

    T = kappa (eps + ft eps_dot)   if eps > 0,   0 otherwise  (slack).

LAKSA does not clip a negative ``T`` when ``eps > 0`` (the damper may push);
``rule="no_compression"`` clips it at zero and ``rule="smooth"`` replaces the switch
by a softplus of width ``smoothing`` for gradient-based optimisation.
"""

from __future__ import annotations

import casadi as ca

SLACK_RULES = ("laksa", "no_compression", "smooth")


def spring_damper_tension(
    eps: ca.SX,
    eps_dot: ca.SX,
    kappa: ca.SX,
    damping_time: ca.SX,
    *,
    rule: str = "laksa",
    smoothing: float = 1e-4,
) -> ca.SX:
    """Tension of an elastic line (dimensionless, positive when pulling)."""
    law = kappa * (eps + damping_time * eps_dot)
    if rule == "laksa":
        return ca.if_else(eps > 0, law, 0.0)
    if rule == "no_compression":
        return ca.if_else(eps > 0, ca.fmax(law, 0.0), 0.0)
    if rule == "smooth":
        w = smoothing
        # overflow-free softplus: max(x, 0) + log1p(exp(-|x|))
        eps_pos = ca.fmax(eps, 0) + w * ca.log1p(ca.exp(-ca.fabs(eps) / w))
        gate = 1 / (1 + ca.exp(-eps / w))
        return kappa * (eps_pos + gate * damping_time * eps_dot)
    raise ValueError(f"unknown slack rule '{rule}'; allowed: {', '.join(SLACK_RULES)}")


def two_line_tensions(u_plus: ca.SX, u_minus: ca.SX, load: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Tensions of two straight lines balancing ``load`` along their unit directions.

    Solves ``lam_+ u_+ + lam_- u_- = load`` in the least-squares sense of the plane of
    the two lines: ``lam_+- = (b_+- - c b_-+)/(1 - c**2)`` with ``c = u_+ . u_-`` and
    ``b_+- = u_+- . load`` (the ideal constraint forces of inextensible lines, recovered
    from Newton's law).
    """
    c = ca.dot(u_plus, u_minus)
    bp, bm = ca.dot(u_plus, load), ca.dot(u_minus, load)
    return (bp - c * bm) / (1 - c**2), (bm - c * bp) / (1 - c**2)
