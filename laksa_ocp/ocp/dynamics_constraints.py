"""The dynamics at the collocation points: one SX function per point and per interval.

The augmented state is ``x = [y; z]`` (model states, control-chain states), the decisions
``v`` the highest control derivatives. At collocation point ``j`` of an interval of
length ``h`` the residual is

    [E 0; 0 I] (sum_r C[r, j] x_r) - h [f; zdot] = 0,

with ``(E, f)`` the model's implicit form (or ``E = I`` and the explicit ODE), so no mass
matrix is inverted. The same point function gives the bounded outputs and the objective
integrands; the interval function maps it over the ``d`` points. The model parameters
``p`` enter the NLP here only (and through the reference scales of the SI conversions):
as numbers, or, in a parametric transcription, as one more input of the point and
interval functions (an NLP parameter).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .path_constraints import output_bounds
from .protocols import CollocationNlp
from .terms import PointContext


def residual_row_scale(tr: CollocationNlp) -> np.ndarray:
    """Constant factors of the collocation residual rows (``spec.scale_residuals``):
    ``1 / max_j |E_ij|`` at the model's default state, so that rows of small
    inertia (a kite's attitude next to its tether: 1e-5 in tether units) weigh as
    much as the others in IPOPT's infeasibility; ones otherwise."""
    scale = np.ones(tr.nx)
    if not tr.spec.scale_residuals or tr.spec.dynamics == "explicit":
        return scale
    m = tr.model
    y0 = np.asarray(m.trim_guess, float) if len(m.trim_guess) else np.zeros(tr.ny)
    E, _ = m.implicit(0.0, y0, np.zeros(m.n_controls), tr.p)
    row = np.max(np.abs(np.asarray(E)), axis=1)
    scale[: tr.ny] = 1.0 / np.maximum(row, 1e-12)
    return scale


# -- symbolic pieces -----------------------------------------------------------


def build_point_functions(tr: CollocationNlp) -> None:
    m = tr.model
    tau = ca.SX.sym("tau")
    x = ca.SX.sym("x", tr.nx)
    v = ca.SX.sym("v", tr.nv)
    xdot = ca.SX.sym("xdot", tr.nx)  # derivative of the collocation polynomial
    y, z = x[: tr.ny], x[tr.ny :]
    u = tr.chains.controls(z, v)
    p = tr.point_parameters
    extra = tr.model_parameter_symbols()
    if tr.spec.dynamics == "explicit":  # the model's ODE: E = I
        E, f = ca.SX.eye(tr.ny), m.ode(tau, y, u, p)
    else:
        E, f = m.implicit(tau, y, u, p)
    E_aug = ca.diagcat(E, ca.SX.eye(tr.nz)) if tr.nz else E
    f_aug = ca.vertcat(f, tr.chains.derivatives(z, v))
    if m.output_function_implicit is not None:
        outs = m.output_function_implicit(tau, y, u, p, xdot[: tr.ny])
    else:
        outs = m.output_function(tau, y, u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    outd = dict(zip(m.output_names, outs, strict=True))
    tr.output_bounds = output_bounds(tr.spec.bounds, m)
    bounded = []
    for b in tr.output_bounds:
        var = m.output(b.name)
        val = outd[b.name] if b.component is None else outd[b.name][b.component]
        if val.numel() != 1:
            raise ValueError(f"bound on vector output '{b.name}' needs a component")
        bounded.append(val * tr.si(var.quantity))
    ctx = PointContext(
        tau=tau,
        y=y,
        u=u,
        v=v,
        outputs=outd,
        si=tr.si,
        model=m,
        v_quantities=[tr.chains.quantity(n) for n in tr.decision_names],
        v_names=tr.decision_names,
        time_scale=tr.time_scale,
    )
    integrands = [t.integrand(ctx) if t.integrand is not None else ca.SX(0) for t in tr.terms]
    tr.point = ca.Function(
        "point",
        [tau, x, v, xdot, *extra],
        [E_aug, f_aug, ca.vertcat(*bounded), ca.vertcat(*integrands)],
        ["tau", "x", "v", "xdot"] + ["p"] * len(extra),
        ["E", "f", "bounded", "integrands"],
    )
    tr.n_bounded = len(bounded)
    tr.n_terms = len(tr.terms)
    # one interval
    S = tr.scheme
    Xk = ca.SX.sym("X", tr.nx, tr.d + 1)
    Vk = ca.SX.sym("V", tr.nv)
    h = ca.SX.sym("h")
    t0 = ca.SX.sym("t0")
    res, bnd, quad = [], [], 0
    for j in range(1, tr.d + 1):
        xp = Xk @ ca.DM(S.C[:, j])
        Ej, fj, bj, qj = tr.point(t0 + h * S.points[j], Xk[:, j], Vk, xp / h, *extra)
        res.append(tr._row_scale * (Ej @ xp - h * fj))
        bnd.append(bj)
        quad = quad + S.W[j - 1] * qj
    tr.interval = ca.Function(
        "interval",
        [Xk, Vk, h, t0, *extra],
        [ca.vertcat(*res), ca.vertcat(*bnd)],
        ["X", "V", "h", "t0"] + ["p"] * len(extra),
        ["residual", "bounded"],
    )
    # the interval's end state has its own function: the continuity constraints are
    # linear, and their Jacobian (evaluated once, at w = 0) must not run through the
    # residuals' derivatives, which can be non-finite there (a reverse sweep multiplies
    # them by zero seeds: 0 * nan; seen on KiteElastic at degree 5)
    tr.interval_end = ca.Function("interval_end", [Xk], [Xk @ ca.DM(S.D)], ["X"], ["x_end"])
    # the objective has its own kernel: its gradient then runs through the
    # integrands alone, not through the residuals (an SX function keeps only what it
    # needs), and the constraints do not evaluate the integrands
    tr.interval_quadrature = ca.Function("interval_quadrature", [Xk, Vk, h, t0, *extra], [quad])


# -- NLP -----------------------------------------------------------------------
