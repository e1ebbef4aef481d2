"""Exact derivatives of the collocation NLP assembled interval by interval.

Only the collocation residuals, the output bounds and the objective quadrature are
nonlinear, and each touches one interval's nodes, decisions and the horizon; so the
Hessian of the Lagrangian and the constraint Jacobian are sums of one small symbolic
(SX) block per interval, mapped over the grid and scattered into the global sparsity.
Every collocation point of an interval sees its node, the decisions, the derivative of
the interpolating polynomial and the horizon, all linear in the interval's variables
(:func:`point_maps`); the per-point kernels (:func:`point_pieces`) do not depend on the
grid and are shared between grids.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .constraints import NONLINEAR_BLOCKS
from .grids import interval_starts
from .layout import sparsity
from .native import compile_function
from .protocols import CollocationNlp


def point_maps(tr: CollocationNlp) -> list[np.ndarray]:
    """Constant matrices ``P_j`` with ``(x_j, v, x'_j[, T]) = P_j (vec X, V[, T])``:
    each collocation point sees its node, the decisions, the polynomial's derivative
    (a fixed combination of the nodes) and the horizon, all linear in the interval's
    variables."""
    nx, nv, d = tr.nx, tr.nv, tr.d
    free_T = tr.T_index is not None
    n_loc = nx * (d + 1) + nv + (1 if free_T else 0)
    n_pt = 2 * nx + nv + (1 if free_T else 0)
    maps = []
    for j in range(1, d + 1):
        P = np.zeros((n_pt, n_loc))
        P[:nx, j * nx : (j + 1) * nx] = np.eye(nx)  # vec(X) is column-major: column j
        P[nx : nx + nv, nx * (d + 1) : nx * (d + 1) + nv] = np.eye(nv)
        for r in range(d + 1):
            P[nx + nv : 2 * nx + nv, r * nx : (r + 1) * nx] = tr.scheme.C[r, j] * np.eye(nx)
        if free_T:
            P[-1, -1] = 1.0
        maps.append(P)
    return maps


def point_pieces(tr: CollocationNlp):
    """Symbols of one collocation point and its residual, bounds and integrands as
    functions of ``z = (x, v, x'[, T])``, with the interval data (and, in a parametric
    transcription, ``tr.p_point``) as parameters."""
    nx, nv = tr.nx, tr.nv
    free_T = tr.T_index is not None
    x, v, xp = ca.SX.sym("x", nx), ca.SX.sym("v", nv), ca.SX.sym("xp", nx)
    T = ca.SX.sym("T") if free_T else ca.SX(tr.spec.horizon.fixed / tr.time_scale)
    frac, cum, tj = ca.SX.sym("frac"), ca.SX.sym("cum"), ca.SX.sym("tj")
    h = frac * T
    E, f, b, q = tr.point(cum * T + h * tj, x, v, xp / h, *tr.model_parameter_symbols())
    res = tr._row_scale * (E @ xp - h * f)
    z = ca.vertcat(x, v, xp, T) if free_T else ca.vertcat(x, v, xp)
    return z, [x, v, xp] + ([T] if free_T else []), (frac, cum, tj), res, b, q


def kernel(tr: CollocationNlp, fn: ca.Function) -> ca.Function:
    """A per-point derivative kernel, compiled to C when ``solver.compile``."""
    if not tr.spec.solver.compile:
        return fn
    return compile_function(fn)


def mapped(tr: CollocationNlp, fn: ca.Function) -> ca.Function:
    """``fn`` mapped over the intervals, on ``solver.threads`` threads."""
    threads = tr.spec.solver.threads
    return fn.map(tr.N, "thread", threads) if threads > 1 else fn.map(tr.N)


def structured_hessian(tr: CollocationNlp) -> ca.Function | None:
    """Exact Hessian of the Lagrangian assembled interval by interval.

    Only the collocation residuals, the output bounds and the objective quadrature
    are nonlinear, and each touches one interval's nodes, decisions and the horizon;
    so the Hessian is the sum of one small symbolic (SX) Hessian per interval,
    mapped over the grid and scattered into the global sparsity. This is several
    times cheaper to evaluate than differentiating the MX graph, and builds in a
    fraction of a second. Returns ``None`` when a term's combination is not affine.
    """
    if not all(t.affine for t in tr.terms):
        return None
    nx, nv, d, N = tr.nx, tr.nv, tr.d, tr.N
    free_T = tr.T_index is not None
    nb = tr.n_bounded
    # Hessian of one point's Lagrangian in its own variables z (small), then mapped
    # to the interval's variables through the constant P_j: H = sum P_j' H_j P_j
    z, z_parts, (frac, cum, tj), res, b, q = point_pieces(tr)
    lr, lb, c = ca.SX.sym("lr", nx), ca.SX.sym("lb", nb), ca.SX.sym("c", tr.n_terms)
    ell = ca.dot(lr, res) + ca.dot(c, q) + (ca.dot(lb, b) if nb else 0)
    pz = tr.model_parameter_symbols()
    if "hessian" not in tr.point_kernels:
        tr.point_kernels["hessian"] = kernel(
            tr,
            ca.Function(
                "point_hessian", [z, frac, cum, tj, lr, lb, c, *pz], [ca.hessian(ell, z)[0]], {"cse": True}
            ),
        )
    Hz = tr.point_kernels["hessian"]
    # the interval function is MX calling the point function (no re-expansion)
    X = ca.MX.sym("X", nx, d + 1)
    V = ca.MX.sym("V", nv)
    T = ca.MX.sym("T") if free_T else None
    frac_k, cum_k = ca.MX.sym("frac"), ca.MX.sym("cum")
    lam_res = ca.MX.sym("lam_res", nx * d)
    lam_b = ca.MX.sym("lam_b", nb * d)
    coef = ca.MX.sym("coef", tr.n_terms)
    track = ca.MX.sym("track")  # lam_f * (1 - s) * rho
    pk = [ca.MX.sym("p", tr.p.size)] if tr.parametric else []
    xi = ca.vertcat(ca.vec(X), V, T) if free_T else ca.vertcat(ca.vec(X), V)
    H = ca.MX(xi.numel(), xi.numel())
    S = tr.scheme
    for j, P in zip(range(1, d + 1), point_maps(tr), strict=True):
        Pd = ca.DM(ca.sparsify(ca.DM(P)))
        zj = Pd @ xi
        Hj = Hz(
            zj,
            frac_k,
            cum_k,
            S.points[j],
            lam_res[(j - 1) * nx : j * nx],
            lam_b[(j - 1) * nb : j * nb],
            frac_k * S.W[j - 1] * coef,
            *pk,
        )
        H += Pd.T @ Hj @ Pd
    nX = nx * (d + 1)
    eye_X = ca.DM(ca.Sparsity.diag(nX, xi.numel()), 1.0)
    H += 2 * track * (eye_X.T @ eye_X)
    H = ca.triu(H)
    ins = [X, V] + ([T] if free_T else []) + [frac_k, cum_k, lam_res, lam_b, coef, track] + pk
    Hk = ca.Function("interval_hessian", ins, [H])
    sp_local = H.sparsity()
    r_loc, c_loc = (np.asarray(a) for a in sp_local.get_triplet())
    # global index of each local variable, per interval
    gidx = []
    for k in range(N):
        g_k = list(tr.X_index[k].T.ravel()) + list(tr.V_index[k])  # vec(X) is column-major
        if free_T:
            g_k.append(tr.T_index)
        gidx.append(np.asarray(g_k))
    rows = np.concatenate([np.minimum(g[r_loc], g[c_loc]) for g in gidx])
    cols = np.concatenate([np.maximum(g[r_loc], g[c_loc]) for g in gidx])
    keys = cols.astype(np.int64) * tr.n_w + rows
    uniq, pos = np.unique(keys, return_inverse=True)  # sorted by (col, row): CasADi order
    sp_global = sparsity(tr.n_w, tr.n_w, uniq % tr.n_w, uniq // tr.n_w)
    A = ca.DM(sparsity(len(uniq), len(keys), pos, np.arange(len(keys))), 1.0)
    w = ca.MX.sym("w", tr.n_w)
    p = ca.MX.sym("p", tr.n_P)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", tr.lbg.size)
    sol = tr.unpack_symbolic(w)
    blk = {b.name: b for b in tr.blocks}
    b0 = blk["collocation"]
    LR = ca.reshape(lam_g[b0.start : b0.start + b0.size], nx * d, N)
    if tr.n_bounded:
        bb = blk["output_bounds"]
        LB = ca.reshape(lam_g[bb.start : bb.start + bb.size], tr.n_bounded * d, N)
    else:
        LB = ca.MX(0, N)
    C = ca.repmat(lam_f * p[0] * ca.DM(tr._term_weights), 1, N) if tr.n_terms else ca.MX(0, N)
    TR = ca.repmat(lam_f * (1 - p[0]) * p[1], 1, N)
    fr = ca.DM(tr.fractions).T
    cu = ca.DM(interval_starts(tr.fractions)).T
    args = (
        [sol["X"], sol["V"]]
        + ([ca.repmat(w[tr.T_index], 1, N)] if free_T else [])
        + [fr, cu, LR, LB, C, TR]
        + tr.model_parameters_of(p)
    )
    blocks = mapped(tr, Hk)(*args)
    H_global = ca.MX(sp_global, ca.mtimes(A, blocks.nz[:]))
    return ca.Function(
        "hess_lag",
        [w, p, lam_f, lam_g],
        [H_global],
        ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )


def structured_jacobian(tr: CollocationNlp) -> ca.Function:
    """Constraint Jacobian assembled from one SX Jacobian per interval.

    The rows of the collocation residuals and output bounds of interval ``k``
    depend on that interval's nodes, decisions and the horizon only; every other
    constraint is linear, so its rows are a constant matrix.
    """
    nx, nv, d, N = tr.nx, tr.nv, tr.d, tr.N
    free_T = tr.T_index is not None
    # Jacobian of one point's residual and bounds in its own variables z, mapped to
    # the interval's variables through the constant P_j
    z, _, (frac, cum, tj), res_z, b_z, _ = point_pieces(tr)
    if "jacobian" not in tr.point_kernels:
        tr.point_kernels["jacobian"] = kernel(
            tr,
            ca.Function(
                "point_jacobian",
                [z, frac, cum, tj, *tr.model_parameter_symbols()],
                [ca.jacobian(res_z, z), ca.jacobian(b_z, z) if tr.n_bounded else ca.SX(0, z.numel())],
                {"cse": True},
            ),
        )
    Jz = tr.point_kernels["jacobian"]
    X = ca.MX.sym("X", nx, d + 1)
    V = ca.MX.sym("V", nv)
    T = ca.MX.sym("T") if free_T else None
    frac_k, cum_k = ca.MX.sym("frac"), ca.MX.sym("cum")
    pk = [ca.MX.sym("p", tr.p.size)] if tr.parametric else []
    xi = ca.vertcat(ca.vec(X), V, T) if free_T else ca.vertcat(ca.vec(X), V)
    rows_r, rows_b = [], []
    for j, P in zip(range(1, d + 1), point_maps(tr), strict=True):
        Pd = ca.DM(ca.sparsify(ca.DM(P)))
        Jr, Jb = Jz(Pd @ xi, frac_k, cum_k, tr.scheme.points[j], *pk)
        rows_r.append(Jr @ Pd)
        rows_b.append(Jb @ Pd)
    Jloc = ca.vertcat(*rows_r, *rows_b)
    ins = [X, V] + ([T] if free_T else []) + [frac_k, cum_k] + pk
    Jk = ca.Function("interval_jacobian", ins, [Jloc])
    r_loc, c_loc = (np.asarray(a) for a in Jloc.sparsity().get_triplet())
    blk = {b.name: b for b in tr.blocks}
    nres, nb = nx * d, tr.n_bounded * d
    rows, cols = [], []
    for k in range(N):
        g_k = list(tr.X_index[k].T.ravel()) + list(tr.V_index[k]) + ([tr.T_index] if free_T else [])
        g_k = np.asarray(g_k)
        row_map = np.concatenate(
            [
                blk["collocation"].start + k * nres + np.arange(nres),
                (blk["output_bounds"].start + k * nb + np.arange(nb)) if nb else np.zeros(0, int),
            ]
        )
        rows.append(row_map[r_loc])
        cols.append(g_k[c_loc])
    rows_nl, cols_nl = np.concatenate(rows), np.concatenate(cols)
    # constant part: the Jacobian of the linear constraints (evaluated once, from their
    # own expressions: differentiated through the whole of g, a reverse sweep would
    # multiply the residuals' derivatives at w = 0 by zero seeds, and 0 * nan = nan)
    w = tr.nlp["x"]
    pm = [tr.p_nlp] if tr.parametric else []
    nonlinear_rows = np.zeros(tr.lbg.size, bool)
    for name in NONLINEAR_BLOCKS:
        if name in blk:
            b = blk[name]
            nonlinear_rows[b.start : b.start + b.size] = True
    if not nonlinear_rows[np.unique(rows_nl)].all():
        raise AssertionError("interval Jacobian rows outside the nonlinear constraint blocks")
    lin_idx = np.nonzero(~nonlinear_rows)[0]
    jlin = ca.Function("jlin", [w, *pm], [ca.jacobian(tr.linear_g, w)])
    Jlin = jlin(np.zeros(tr.n_w), *([tr.p] if tr.parametric else []))
    Jlin = ca.DM(Jlin)
    lr, lc = (np.asarray(a) for a in Jlin.sparsity().get_triplet())
    lv = np.asarray(Jlin.nonzeros())
    rows_all = np.concatenate([rows_nl, lin_idx[lr]])
    cols_all = np.concatenate([cols_nl, lc])
    keys = cols_all.astype(np.int64) * tr.lbg.size + rows_all
    uniq, pos = np.unique(keys, return_inverse=True)
    m = tr.lbg.size
    sp = sparsity(m, tr.n_w, uniq % m, uniq // m)
    n_nl = len(rows_nl)
    A = ca.DM(sparsity(len(uniq), n_nl, pos[:n_nl], np.arange(n_nl)), 1.0)
    c0 = np.zeros(len(uniq))
    np.add.at(c0, pos[n_nl:], lv)
    wm = ca.MX.sym("w", tr.n_w)
    p = ca.MX.sym("p", tr.n_P)
    sol = tr.unpack_symbolic(wm)
    fr = ca.DM(tr.fractions).T
    cu = ca.DM(interval_starts(tr.fractions)).T
    args = [sol["X"], sol["V"]] + ([ca.repmat(wm[tr.T_index], 1, N)] if free_T else []) + [fr, cu]
    blocks = mapped(tr, Jk)(*args, *tr.model_parameters_of(p))
    J = ca.MX(sp, ca.mtimes(A, blocks.nz[:]) + ca.DM(c0))
    g = ca.Function("g", [w, *pm], [tr.nlp["g"]])(wm, *tr.model_parameters_of(p))
    return ca.Function("jac_g", [wm, p], [g, J], ["x", "p"], ["g", "jac_g_x"])
