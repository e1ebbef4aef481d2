"""The output-error least-squares problem transcribed by direct collocation.

Unknowns: the free parameters (scaled by their starting magnitude) and the model state
on a Radau collocation grid whose mesh points are every ``q``-th sample time. The state
at a sample between mesh points is an unknown too, tied to the collocation polynomial of
its interval by a linear constraint, so every measurement touches one state vector.
Constraints: the model's implicit equations ``E(y) dy/dtau = f(tau, y, u, p)`` at every
collocation point, written in physical time (``dy/dtau = T(p) dy/dt``, so parameters
that set the time scale may be free too), with the recorded controls interpolated
linearly between samples. Objective: half the sum of squared weighted residuals
``r_sk = (h_s(t_k, y_k, u_k, p) - z_sk) / sigma_sk`` over the observed samples, plus
optional a-priori residuals on the parameters.

Radau IIA collocation is L-stable, so the stiff elastic lines of KiteSurf need no small
steps, and the simultaneous formulation keeps unstable motions (KiteSurf's lateral mode)
tied to the data at every sample instead of integrating them open loop.

The derivatives IPOPT needs are assembled from small symbolic (SX) kernels, one per
interval or sample, mapped over the grid: the constraint Jacobian, and the Hessian of the
Lagrangian (exact, or with the Gauss-Newton part ``J_r' J_r`` of the objective). Differentiating the
mapped MX graph instead costs about ten times more.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from ..quantities import quantity
from .layout import OutputErrorLayout
from .measurements import measurement_function


def _entries_matrix(
    flat: ca.MX, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int], *, triangle: bool = False
) -> ca.MX:
    """The sparse ``shape`` MX matrix with ``flat[q]`` added at ``(rows[q], cols[q])``
    (upper triangle with ``triangle``: ``(min, max)`` of the pair)."""
    n_rows, _ = shape
    rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
    if triangle:
        rows, cols = np.minimum(rows, cols), np.maximum(rows, cols)
    keys = cols * n_rows + rows
    uniq, pos = np.unique(keys, return_inverse=True)
    sp = ca.Sparsity.triplet(n_rows, shape[1], (uniq % n_rows).tolist(), (uniq // n_rows).tolist())
    if uniq.size == keys.size:
        return ca.MX(sp, flat[np.argsort(keys, kind="stable").tolist()])
    A = ca.DM(ca.Sparsity.triplet(uniq.size, keys.size, pos.tolist(), list(range(keys.size))), 1.0)
    return ca.MX(sp, ca.mtimes(A, flat))


def _triplets(sp: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    r, c = sp.get_triplet()
    return np.asarray(r, np.int64), np.asarray(c, np.int64)


@dataclass
class OutputErrorTranscription(OutputErrorLayout):
    """Collocation NLP of one identification: its constraints, residuals and derivatives.

    The parameters of :class:`~laksa_ocp.identification.layout.OutputErrorLayout` (the
    grid and the layout), then:

    Parameters
    ----------
    kernel
        Applied to every derivative kernel before it is mapped (e.g. compilation to C).
    kernels
        Kernels already built, by name (shared between the windows of one identification).
    """

    kernel: Callable[[ca.Function], ca.Function] | None = None
    kernels: dict[str, ca.Function] = field(default_factory=dict, repr=False)

    # -- symbolic pieces (SX) ---------------------------------------------------------
    def _symbolic_parameters(self, xi: ca.SX) -> ca.SX:
        entries = [ca.SX(v) for v in self.p_fixed]
        for j, i in enumerate(self.free):
            entries[i] = xi[j] * self.theta_scale[j]
        return ca.vertcat(*entries)

    def _dimensionless_controls(self, u_si: ca.SX, p: ca.SX) -> ca.SX:
        L, T, F = self.model.scales(p)
        return ca.vertcat(
            *[u_si[i] / quantity(c.quantity).scale(L, T, F) for i, c in enumerate(self.model.controls)]
        )

    @cached_property
    def _interval_expressions(self):
        m, nx, d, nu = self.model, self.nx, self.degree, self.nu
        S = self.scheme
        xa, Y = ca.SX.sym("xa", nx), ca.SX.sym("Y", nx * d)
        U, xi = ca.SX.sym("U", nu * d), ca.SX.sym("xi", self.nf)
        ta, h = ca.SX.sym("ta"), ca.SX.sym("h")
        p = self._symbolic_parameters(xi)
        T = m.scales(p)[1]
        cols = [xa] + [Y[j * nx : (j + 1) * nx] for j in range(d)]
        res = []
        for j in range(1, d + 1):
            dydt = sum(S.C[r, j] * cols[r] for r in range(d + 1)) / h
            uj = self._dimensionless_controls(U[(j - 1) * nu : j * nu], p)
            E, f = m.implicit((ta + S.points[j] * h) / T, cols[j], uj, p)
            res.append(ca.mtimes(E, T * dydt) - f)
        # local variables in NLP order: the interval's d + 1 state columns, then xi
        return ca.vertcat(xa, Y, xi), [xa, Y, U, xi, ta, h], ca.vertcat(*res)

    @cached_property
    def _sample_expressions(self):
        m = self.model
        hfun = measurement_function(m, self.measured.refs)
        y, u = ca.SX.sym("y", self.nx), ca.SX.sym("u", self.nu)
        xi, t = ca.SX.sym("xi", self.nf), ca.SX.sym("t")
        zk, wk = ca.SX.sym("zk", self.n_sig), ca.SX.sym("wk", self.n_sig)  # measured, weights
        p = self._symbolic_parameters(xi)
        T = m.scales(p)[1]
        hval = hfun(t / T, y, self._dimensionless_controls(u, p), p)
        return ca.vertcat(y, xi), [y, u, xi, t, zk, wk], wk * (hval - zk), hval

    def _kernel_function(self, name: str, build: Callable[[], ca.Function]) -> ca.Function:
        if name not in self.kernels:
            fn = build()
            self.kernels[name] = self.kernel(fn) if self.kernel is not None else fn
        return self.kernels[name]

    # -- numeric inputs of the mapped kernels --------------------------------------------
    @cached_property
    def _interval_data(self) -> list[np.ndarray]:
        d, nu, M = self.degree, self.nu, self.M
        Uc = self.column_controls()[:, 1:]  # (nu, M d)
        return [Uc.T.reshape(M, d * nu).T, self.mesh_time[:-1][None, :], np.diff(self.mesh_time)[None, :]]

    @cached_property
    def _sample_data(self) -> list[np.ndarray]:
        W = self.measured.weights.T  # (n_sig, n)
        Zd = np.where(W > 0, np.nan_to_num(self.measured.values.T), 0.0)
        return [self.controls.T, self.time[None, :], Zd, W]

    def _interval_args(self, w: ca.MX) -> list:
        nx, d, M = self.nx, self.degree, self.M
        Z = ca.reshape(w[self.nf : self.nf + nx * self.n_cols], nx, self.n_cols)
        Xa = Z[:, list(range(0, M * d, d))]
        Y = ca.reshape(Z[:, 1:], nx * d, M)
        U, ta, h = (ca.DM(a) for a in self._interval_data)
        return [Xa, Y, U, w[: self.nf], ta, h]

    def _sample_args(self, w: ca.MX) -> list:
        idx = (self.sample_offset[:, None] + np.arange(self.nx)[None, :]).ravel()
        Ys = ca.reshape(w[idx.tolist()], self.nx, self.time.size)
        U, t, Zd, W = (ca.DM(a) for a in self._sample_data)
        return [Ys, U, w[: self.nf], t, Zd, W]

    # -- NLP expressions -----------------------------------------------------------------
    def constraints(self, w: ca.MX) -> ca.MX:
        """Collocation residuals of every interval, then the inner-sample links."""
        _, ins, res = self._interval_expressions
        R = self._kernel_function("residual", lambda: ca.Function("interval_residual", ins, [res]))
        g = ca.vec(R.map("residuals", "serial", self.M, [3], [])(*self._interval_args(w)))
        if not self.n_inner:
            return g
        rows, cols, vals = self._link_jacobian
        n_links = self.n_g - self.n_collocation
        A = ca.DM(
            ca.Sparsity.triplet(n_links, self.n_w, (rows - self.n_collocation).tolist(), cols.tolist()), 1.0
        )
        A.nz[:] = vals[np.lexsort((rows, cols))].tolist()
        return ca.vertcat(g, ca.mtimes(A, w))

    def residuals(self, w: ca.MX) -> ca.MX:
        """Weighted measurement residuals sample by sample (``n_data``, 0 where missing),
        then the prior residuals."""
        _, ins, r, _ = self._sample_expressions
        Rk = self._kernel_function("sample_residual", lambda: ca.Function("sample_residual", ins, [r]))
        rr = ca.vec(Rk.map("sample_residuals", "serial", self.time.size, [2], [])(*self._sample_args(w)))
        if not self.prior_rows.size:
            return rr
        k = self.prior_rows
        return ca.vertcat(rr, ca.DM(self.prior_weight[k]) * (w[k.tolist()] - ca.DM(self.prior_center[k])))

    def predictions(self, w: ca.MX) -> ca.MX:
        """Predicted measured signals (SI), ``(n_sig, n)``."""
        _, ins, _, hval = self._sample_expressions
        Hk = ca.Function("sample_prediction", ins, [hval])
        return Hk.map("predictions", "serial", self.time.size, [2], [])(*self._sample_args(w))

    def constraint_jacobian(self, w: ca.MX) -> ca.MX:
        """Sparse ``d g / d w``: one SX Jacobian per interval, the constant links."""
        z, ins, res = self._interval_expressions
        Jk = self._kernel_function(
            "jacobian", lambda: ca.Function("interval_jacobian", ins, [ca.jacobian(res, z)])
        )
        r_loc, c_loc = _triplets(Jk.sparsity_out(0))
        blocks = Jk.map("jacobians", "serial", self.M, [3], [])(*self._interval_args(w))
        n_res = self.nx * self.degree
        rows = (np.arange(self.M)[:, None] * n_res + r_loc[None, :]).ravel()
        cols = self._interval_global(c_loc).ravel()
        flat = ca.vec(blocks.nz[:])
        if self.n_inner:
            lr, lc, lv = self._link_jacobian
            rows, cols = np.concatenate([rows, lr]), np.concatenate([cols, lc])
            flat = ca.vertcat(flat, ca.DM(lv))
        return _entries_matrix(flat, rows, cols, (self.n_g, self.n_w))

    def residual_jacobian(self, w: ca.MX) -> ca.MX:
        """Sparse ``d r / d w`` from one SX Jacobian per sample."""
        z, ins, r, _ = self._sample_expressions
        Jk = self._kernel_function(
            "sample_jacobian", lambda: ca.Function("sample_jacobian", ins, [ca.jacobian(r, z)])
        )
        r_loc, c_loc = _triplets(Jk.sparsity_out(0))
        n = self.time.size
        blocks = Jk.map("sample_jacobians", "serial", n, [2], [])(*self._sample_args(w))
        rows = (np.arange(n)[:, None] * self.n_sig + r_loc[None, :]).ravel()
        cols = self._sample_global(c_loc).ravel()
        flat = ca.vec(blocks.nz[:])
        if self.prior_rows.size:
            k = self.prior_rows
            rows = np.concatenate([rows, self.n_data + np.arange(k.size)])
            cols = np.concatenate([cols, k])
            flat = ca.vertcat(flat, ca.DM(self.prior_weight[k]))
        return _entries_matrix(flat, rows, cols, (self.n_r, self.n_w))

    def hessian(
        self, w: ca.MX, lam_f: ca.MX, lam_g: ca.MX, *, objective_exact: bool, constraints_exact: bool
    ) -> ca.MX:
        """Upper triangle of the Hessian of the Lagrangian ``lam_f f + lam_g' g``.

        The objective's part is exact or its Gauss-Newton part ``lam_f J_r' J_r`` (the
        measurement functions' curvature times the residuals left out); the constraints'
        part ``lam_g' g''`` is exact or left out."""
        exact = objective_exact
        z, ins, r, _ = self._sample_expressions
        lf = ca.SX.sym("lam_f")
        if exact:
            Hloc = ca.hessian(0.5 * lf * ca.sumsqr(r), z)[0]
        else:
            Jr = ca.jacobian(r, z)
            Hloc = lf * ca.mtimes(Jr.T, Jr)
        name = "sample_hessian" if exact else "sample_gauss_newton"
        Hk = self._kernel_function(name, lambda: ca.Function(name, [*ins, lf], [ca.triu(Hloc)]))
        n = self.time.size
        blocks = Hk.map("sample_hessians", "serial", n, [2, 6], [])(*self._sample_args(w), lam_f)
        r_loc, c_loc = _triplets(Hk.sparsity_out(0))
        gi = self._sample_global(np.arange(z.numel()))
        entries, rows, cols = [ca.vec(blocks.nz[:])], [gi[:, r_loc].ravel()], [gi[:, c_loc].ravel()]
        if self.prior_rows.size:
            k = self.prior_rows
            entries.append(lam_f * ca.DM(self.prior_weight[k] ** 2))
            rows.append(k)
            cols.append(k)
        if constraints_exact:
            z_i, ins_i, res = self._interval_expressions
            lr = ca.SX.sym("lam", res.numel())
            Hi = self._kernel_function(
                "interval_hessian",
                lambda: ca.Function(
                    "interval_hessian", [*ins_i, lr], [ca.triu(ca.hessian(ca.dot(lr, res), z_i)[0])]
                ),
            )
            LG = ca.reshape(lam_g[: self.n_collocation], res.numel(), self.M)
            blocks_i = Hi.map("interval_hessians", "serial", self.M, [3], [])(*self._interval_args(w), LG)
            ri, ci = _triplets(Hi.sparsity_out(0))
            gi_i = self._interval_global(np.arange(z_i.numel()))
            entries.append(ca.vec(blocks_i.nz[:]))
            rows.append(gi_i[:, ri].ravel())
            cols.append(gi_i[:, ci].ravel())
        flat = ca.vertcat(*entries)
        return _entries_matrix(
            flat, np.concatenate(rows), np.concatenate(cols), (self.n_w, self.n_w), triangle=True
        )

    def nlp_functions(self, hessian: str = "exact") -> dict:
        """The ``nlp`` dict and the ``jac_g``/``hess_lag`` options of :func:`casadi.nlpsol`.

        ``hessian``: ``"exact"``; ``"gauss-newton"`` (objective's Gauss-Newton part, no
        constraint curvature); ``"hybrid"`` (objective's Gauss-Newton part, exact
        constraint curvature)."""
        if hessian not in ("exact", "gauss-newton", "hybrid"):
            raise ValueError(f"hessian must be 'exact', 'gauss-newton' or 'hybrid', got {hessian!r}")
        w = ca.MX.sym("w", self.n_w)
        pp = ca.MX.sym("p", 0)
        g = self.constraints(w)
        jac_g = ca.Function("jac_g", [w, pp], [g, self.constraint_jacobian(w)], ["x", "p"], ["g", "jac_g_x"])
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        hess = ca.Function(
            "hess_lag",
            [w, pp, lam_f, lam_g],
            [
                self.hessian(
                    w,
                    lam_f,
                    lam_g,
                    objective_exact=hessian == "exact",
                    constraints_exact=hessian != "gauss-newton",
                )
            ],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )
        return {
            "nlp": {"x": w, "f": 0.5 * ca.sumsqr(self.residuals(w)), "g": g},
            "jac_g": jac_g,
            "hess_lag": hess,
        }
