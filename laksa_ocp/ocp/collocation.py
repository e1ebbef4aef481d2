"""Direct collocation of an :class:`~laksa_ocp.ocp.spec.OcpSpec` on any model.

The augmented state is ``x = [y; z]``: the model states and the control-chain states;
the decisions per interval are the highest control derivatives ``v`` (piecewise
constant). Dynamics enter through the model's implicit form ``E(y) ydot = f``:

    [E 0; 0 I] (sum_r C[r, j] x_r) = h [f; zdot]   at each collocation point j,

so no mass matrix is inverted. Time is dimensionless (tau), the horizon ``T`` a decision
variable when free. One SX function per interval is mapped over the grid and called on
MX, which keeps the NLP graph small and fast to build.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model import Model
from .chains import ControlChains
from .scheme import CollocationScheme, collocation_scheme
from .spec import OcpSpec
from .terms import PointContext, TermImpl, build_term


@dataclass
class Guess:
    """Initial guess: node values of the augmented state and the decisions.

    ``X`` has shape ``(N, nx, d + 1)``, ``XN`` ``(nx,)``, ``V`` ``(N, nv)``, ``T`` the
    horizon in tau units.
    """

    X: np.ndarray
    XN: np.ndarray
    V: np.ndarray
    T: float


@dataclass
class _Block:
    name: str
    start: int
    size: int


def _sparsity(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> ca.Sparsity:
    """``ca.Sparsity.triplet`` from integer arrays (passed as Python ints: CasADi converts
    NumPy integer scalars one by one, ten times slower on the large grids)."""
    return ca.Sparsity.triplet(n_rows, n_cols, np.asarray(rows).tolist(), np.asarray(cols).tolist())


@dataclass
class Transcription:
    """The NLP of an optimal-control problem (built on construction)."""

    model: Model
    p: np.ndarray
    spec: OcpSpec
    scheme: CollocationScheme = field(init=False)
    chains: ControlChains = field(init=False)
    #: per-point derivative kernels, built on first use; they do not depend on the grid,
    #: so :meth:`on_grid` shares them with the transcriptions it makes
    point_kernels: dict[str, ca.Function] = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        m, spec = self.model, self.spec
        self.p = np.asarray(self.p, float)
        self.length, self.time_scale, self.force = m.reference_scales(self.p)
        self.scheme = collocation_scheme(spec.collocation.degree, spec.collocation.scheme)
        self.chains = ControlChains.for_spec(m, self.p, spec)
        self.state_names = m.state_names + self.chains.state_names
        self.decision_names = self.chains.decision_names
        self.ny, self.nz = m.n_states, len(self.chains.state_names)
        self.nx, self.nv = self.ny + self.nz, len(self.decision_names)
        self.N, self.d = spec.collocation.intervals, spec.collocation.degree
        self.fractions = np.asarray(spec.collocation.fractions())
        self.terms: list[TermImpl] = [build_term(t.kind, t.options, m) for t in spec.objective]
        self._validate()
        self._row_scale = ca.DM(self._residual_row_scale())
        self._build_point_function()
        self._build_nlp()

    def on_grid(self, collocation) -> Transcription:
        """The same problem on another grid (a :class:`~laksa_ocp.ocp.spec.Collocation`),
        sharing this transcription's per-point derivative kernels."""
        from dataclasses import replace

        other = Transcription(self.model, self.p, replace(self.spec, collocation=collocation))
        other.point_kernels = self.point_kernels
        return other

    # -- helpers -------------------------------------------------------------------
    def si(self, quantity_name: str) -> float:
        return self.model.si_factor(quantity_name, self.p)

    def state_quantity(self, name: str) -> str:
        if name in self.model.state_names:
            return self.model.states[self.model.state_index(name)].quantity
        return self.chains.quantity(name)

    def _validate(self) -> None:
        m, spec = self.model, self.spec
        known = set(self.state_names) | set(self.decision_names) | set(m.output_names)
        for b in spec.bounds:
            if b.name not in known:
                raise KeyError(
                    f"bound on unknown variable '{b.name}'; states: {self.state_names}, "
                    f"decisions: {self.decision_names}, outputs: see model.output_names"
                )
        names = list(spec.initial) + list(spec.final) + [wp.name for wp in spec.waypoints]
        names += list(spec.windings)
        for name in names + ([spec.phase_fix[0]] if spec.phase_fix else []):
            if name not in self.state_names:
                raise KeyError(f"boundary condition on unknown state '{name}'")
        for c in list(spec.free_controls) + list(spec.fixed_controls):
            if c not in self.chains.base_controls:
                raise KeyError(f"'{c}' is not a base control of model '{m.name}'")

    @property
    def winding_offsets(self) -> np.ndarray:
        """``x(T) - x(0)`` of a periodic solution: 2 pi per declared winding."""
        off = np.zeros(self.nx)
        for name, turns in self.spec.windings.items():
            off[self.state_names.index(name)] = 2 * np.pi * turns
        return off

    def _residual_row_scale(self) -> np.ndarray:
        """Constant factors of the collocation residual rows (``spec.scale_residuals``):
        ``1 / max_j |E_ij|`` at the model's default state, so that rows of small
        inertia (a kite's attitude next to its tether: 1e-5 in tether units) weigh as
        much as the others in IPOPT's infeasibility; ones otherwise."""
        scale = np.ones(self.nx)
        if not self.spec.scale_residuals or self.spec.dynamics == "explicit":
            return scale
        m = self.model
        y0 = np.asarray(m.trim_guess, float) if len(m.trim_guess) else np.zeros(self.ny)
        E, _ = m.implicit(0.0, y0, np.zeros(m.n_controls), self.p)
        row = np.max(np.abs(np.asarray(E)), axis=1)
        scale[: self.ny] = 1.0 / np.maximum(row, 1e-12)
        return scale

    # -- symbolic pieces -----------------------------------------------------------
    def _build_point_function(self) -> None:
        m = self.model
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", self.nx)
        v = ca.SX.sym("v", self.nv)
        xdot = ca.SX.sym("xdot", self.nx)  # derivative of the collocation polynomial
        y, z = x[: self.ny], x[self.ny :]
        u = self.chains.controls(z, v)
        if self.spec.dynamics == "explicit":  # the model's ODE: E = I
            E, f = ca.SX.eye(self.ny), m.ode(tau, y, u, self.p)
        else:
            E, f = m.implicit(tau, y, u, self.p)
        E_aug = ca.diagcat(E, ca.SX.eye(self.nz)) if self.nz else E
        f_aug = ca.vertcat(f, self.chains.derivatives(z, v))
        if m.output_function_implicit is not None:
            outs = m.output_function_implicit(tau, y, u, self.p, xdot[: self.ny])
        else:
            outs = m.output_function(tau, y, u, self.p)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        outd = dict(zip(m.output_names, outs, strict=True))
        self.output_bounds = [b for b in self.spec.bounds if b.name in m.output_names]
        bounded = []
        for b in self.output_bounds:
            var = m.output(b.name)
            val = outd[b.name] if b.component is None else outd[b.name][b.component]
            if val.numel() != 1:
                raise ValueError(f"bound on vector output '{b.name}' needs a component")
            bounded.append(val * self.si(var.quantity))
        ctx = PointContext(
            tau=tau,
            y=y,
            u=u,
            v=v,
            outputs=outd,
            si=self.si,
            model=m,
            v_quantities=[self.chains.quantity(n) for n in self.decision_names],
            v_names=self.decision_names,
            time_scale=self.time_scale,
        )
        integrands = [t.integrand(ctx) if t.integrand is not None else ca.SX(0) for t in self.terms]
        self.point = ca.Function(
            "point",
            [tau, x, v, xdot],
            [E_aug, f_aug, ca.vertcat(*bounded), ca.vertcat(*integrands)],
            ["tau", "x", "v", "xdot"],
            ["E", "f", "bounded", "integrands"],
        )
        self.n_bounded = len(bounded)
        self.n_terms = len(self.terms)
        # one interval
        S = self.scheme
        Xk = ca.SX.sym("X", self.nx, self.d + 1)
        Vk = ca.SX.sym("V", self.nv)
        h = ca.SX.sym("h")
        t0 = ca.SX.sym("t0")
        res, bnd, quad = [], [], 0
        for j in range(1, self.d + 1):
            xp = Xk @ ca.DM(S.C[:, j])
            Ej, fj, bj, qj = self.point(t0 + h * S.points[j], Xk[:, j], Vk, xp / h)
            res.append(self._row_scale * (Ej @ xp - h * fj))
            bnd.append(bj)
            quad = quad + S.W[j - 1] * qj
        x_end = Xk @ ca.DM(S.D)
        self.interval = ca.Function(
            "interval",
            [Xk, Vk, h, t0],
            [ca.vertcat(*res), x_end, ca.vertcat(*bnd)],
            ["X", "V", "h", "t0"],
            ["residual", "x_end", "bounded"],
        )
        # the objective has its own kernel: its gradient then runs through the
        # integrands alone, not through the residuals (an SX function keeps only what it
        # needs), and the constraints do not evaluate the integrands
        self.interval_quadrature = ca.Function("interval_quadrature", [Xk, Vk, h, t0], [quad])

    # -- NLP -----------------------------------------------------------------------
    def _build_nlp(self) -> None:
        spec, N, d, nx, nv = self.spec, self.N, self.d, self.nx, self.nv
        free_T = spec.horizon.fixed is None
        self.control_of = spec.collocation.controls()
        n_controls = int(self.control_of[-1]) + 1
        n_w = (1 if free_T else 0) + N * nx * (d + 1) + n_controls * nv + nx
        w = ca.MX.sym("w", n_w)
        self.n_w = n_w
        off = 0
        if free_T:
            T = w[0]
            off = 1
        else:
            T = ca.MX(spec.horizon.fixed / self.time_scale)
        self.T_index = 0 if free_T else None
        self.X_index = np.zeros((N, nx, d + 1), dtype=int)
        self.V_index = np.zeros((N, nv), dtype=int)
        Xs, Vs = [], []
        for k in range(N):
            idx = off + np.arange(nx * (d + 1)).reshape(d + 1, nx).T  # column-major blocks
            self.X_index[k] = idx
            Xs.append(ca.reshape(w[off : off + nx * (d + 1)], nx, d + 1))
            off += nx * (d + 1)
            if k > 0 and self.control_of[k] == self.control_of[k - 1]:
                self.V_index[k] = self.V_index[k - 1]  # the same control interval
                Vs.append(Vs[-1])
                continue
            self.V_index[k] = off + np.arange(nv)
            Vs.append(w[off : off + nv])
            off += nv
        self.XN_index = off + np.arange(nx)
        XN = w[off : off + nx]
        h = T * ca.DM(self.fractions).T
        t0 = T * ca.DM(np.concatenate([[0.0], np.cumsum(self.fractions)[:-1]])).T
        F = self.interval.map(N)
        nodes_V = ca.horzcat(*Vs) if nv else ca.MX(0, N)
        res, x_end, bnd = F(ca.horzcat(*Xs), nodes_V, h, t0)
        quad = self.interval_quadrature.map(N)(ca.horzcat(*Xs), nodes_V, h, t0)
        g, lbg, ubg, blocks = [], [], [], []

        def add(name: str, expr: ca.MX, lo, hi) -> None:
            expr = ca.vec(expr)
            n = expr.numel()
            blocks.append(_Block(name, sum(b.size for b in blocks), n))
            g.append(expr)
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))

        add("collocation", res, 0.0, 0.0)
        starts = ca.horzcat(*[X[:, 0] for X in Xs[1:]], XN)
        add("continuity", x_end - starts, 0.0, 0.0)
        x0 = Xs[0][:, 0]
        if spec.periodic:
            add("periodicity", XN - x0, self.winding_offsets, self.winding_offsets)
        if spec.phase_fix:
            name, val = spec.phase_fix
            i = self.state_names.index(name)
            add(
                f"phase_fix:{name}",
                x0[i],
                val / self.si(self.state_quantity(name)),
                val / self.si(self.state_quantity(name)),
            )
        for name, val in spec.initial.items():
            i = self.state_names.index(name)
            vv = val / self.si(self.state_quantity(name))
            add(f"initial:{name}", x0[i], vv, vv)
        for name, val in spec.final.items():
            i = self.state_names.index(name)
            vv = val / self.si(self.state_quantity(name))
            add(f"final:{name}", XN[i], vv, vv)
        for wp in spec.waypoints:
            i = self.state_names.index(wp.name)
            k = self.boundary_index(wp.fraction)
            node = XN if k == N else Xs[k][:, 0]
            sc = self.si(self.state_quantity(wp.name))
            add(f"waypoint:{wp.name}@{wp.fraction:g}", node[i], wp.lower / sc, wp.upper / sc)
        if self.n_bounded:
            nb = self.n_bounded
            lo = np.tile([b.lower for b in self.output_bounds], d)
            hi = np.tile([b.upper for b in self.output_bounds], d)
            add("output_bounds", bnd, np.tile(lo, N), np.tile(hi, N))
            self.bound_labels = [
                f"{b.name}{'' if b.component is None else f'[{b.component}]'}" for b in self.output_bounds
            ]
            self._nb = nb
        means = quad @ ca.DM(self.fractions) if self.n_terms else ca.MX(0, 1)
        T_si = T * self.time_scale
        J = 0
        term_values = []
        for t, impl, i in zip(spec.objective, self.terms, range(self.n_terms), strict=True):
            val = impl.combine(means[i], T_si)
            term_values.append(val)
            J = J + t.weight * (-1 if t.sense == "max" else 1) * val
        self.blocks = blocks
        self._term_weights = [t.weight * (-1 if t.sense == "max" else 1) for t in spec.objective]
        # homotopy parameters: cost = s * J + (1 - s) * rho * sum of squared deviations
        # of the state nodes from a reference (the guess); s = 1 is the problem itself
        P = ca.MX.sym("P", 2 + self.n_w)
        s_h, rho = P[0], P[1]
        w_ref = P[2:]
        node_idx = self._tracked_indices()
        dev = w[node_idx.tolist()] - w_ref[node_idx.tolist()]
        J_total = s_h * J + (1 - s_h) * rho * ca.sumsqr(dev)
        self.n_P = 2 + self.n_w
        self.nlp = {"x": w, "f": J_total, "g": ca.vertcat(*g), "p": P}
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.term_function = ca.Function("terms", [w], [ca.vertcat(*term_values)])
        self.lbw, self.ubw = self._variable_bounds()

    def _tracked_indices(self) -> np.ndarray:
        """Indices of the state nodes of every interval (tracked in the homotopy)."""
        return np.sort(np.concatenate([self.X_index[k].ravel() for k in range(self.N)]))

    def parameters(self, s: float = 1.0, rho: float = 0.0, reference: np.ndarray | None = None) -> np.ndarray:
        """NLP parameter vector of the homotopy ``s * J + (1 - s) * rho * |X - X_ref|^2``.

        ``s = 1`` is the problem as declared; ``s = 0`` tracks ``reference`` (the
        packed guess) subject to the dynamics and every constraint.
        """
        ref = np.zeros(self.n_w) if reference is None else np.asarray(reference, float)
        return np.concatenate([[s, rho], ref])

    def _point_maps(self) -> list[np.ndarray]:
        """Constant matrices ``P_j`` with ``(x_j, v, x'_j[, T]) = P_j (vec X, V[, T])``:
        each collocation point sees its node, the decisions, the polynomial's derivative
        (a fixed combination of the nodes) and the horizon, all linear in the interval's
        variables."""
        nx, nv, d = self.nx, self.nv, self.d
        free_T = self.T_index is not None
        n_loc = nx * (d + 1) + nv + (1 if free_T else 0)
        n_pt = 2 * nx + nv + (1 if free_T else 0)
        maps = []
        for j in range(1, d + 1):
            P = np.zeros((n_pt, n_loc))
            P[:nx, j * nx : (j + 1) * nx] = np.eye(nx)  # vec(X) is column-major: column j
            P[nx : nx + nv, nx * (d + 1) : nx * (d + 1) + nv] = np.eye(nv)
            for r in range(d + 1):
                P[nx + nv : 2 * nx + nv, r * nx : (r + 1) * nx] = self.scheme.C[r, j] * np.eye(nx)
            if free_T:
                P[-1, -1] = 1.0
            maps.append(P)
        return maps

    def _point_pieces(self):
        """Symbols of one collocation point and its residual, bounds and integrands as
        functions of ``z = (x, v, x'[, T])``, with the interval data as parameters."""
        nx, nv = self.nx, self.nv
        free_T = self.T_index is not None
        x, v, xp = ca.SX.sym("x", nx), ca.SX.sym("v", nv), ca.SX.sym("xp", nx)
        T = ca.SX.sym("T") if free_T else ca.SX(self.spec.horizon.fixed / self.time_scale)
        frac, cum, tj = ca.SX.sym("frac"), ca.SX.sym("cum"), ca.SX.sym("tj")
        h = frac * T
        E, f, b, q = self.point(cum * T + h * tj, x, v, xp / h)
        res = self._row_scale * (E @ xp - h * f)
        z = ca.vertcat(x, v, xp, T) if free_T else ca.vertcat(x, v, xp)
        return z, [x, v, xp] + ([T] if free_T else []), (frac, cum, tj), res, b, q

    def _kernel(self, fn: ca.Function) -> ca.Function:
        """A per-point derivative kernel, compiled to C when ``solver.compile``."""
        if not self.spec.solver.compile:
            return fn
        from .native import compile_function

        return compile_function(fn)

    def _mapped(self, fn: ca.Function) -> ca.Function:
        """``fn`` mapped over the intervals, on ``solver.threads`` threads."""
        threads = self.spec.solver.threads
        return fn.map(self.N, "thread", threads) if threads > 1 else fn.map(self.N)

    def structured_hessian(self) -> ca.Function | None:
        """Exact Hessian of the Lagrangian assembled interval by interval.

        Only the collocation residuals, the output bounds and the objective quadrature
        are nonlinear, and each touches one interval's nodes, decisions and the horizon;
        so the Hessian is the sum of one small symbolic (SX) Hessian per interval,
        mapped over the grid and scattered into the global sparsity. This is several
        times cheaper to evaluate than differentiating the MX graph, and builds in a
        fraction of a second. Returns ``None`` when a term's combination is not affine.
        """
        if not all(t.affine for t in self.terms):
            return None
        nx, nv, d, N = self.nx, self.nv, self.d, self.N
        free_T = self.T_index is not None
        nb = self.n_bounded
        # Hessian of one point's Lagrangian in its own variables z (small), then mapped
        # to the interval's variables through the constant P_j: H = sum P_j' H_j P_j
        z, z_parts, (frac, cum, tj), res, b, q = self._point_pieces()
        lr, lb, c = ca.SX.sym("lr", nx), ca.SX.sym("lb", nb), ca.SX.sym("c", self.n_terms)
        ell = ca.dot(lr, res) + ca.dot(c, q) + (ca.dot(lb, b) if nb else 0)
        if "hessian" not in self.point_kernels:
            self.point_kernels["hessian"] = self._kernel(
                ca.Function(
                    "point_hessian", [z, frac, cum, tj, lr, lb, c], [ca.hessian(ell, z)[0]], {"cse": True}
                )
            )
        Hz = self.point_kernels["hessian"]
        # the interval function is MX calling the point function (no re-expansion)
        X = ca.MX.sym("X", nx, d + 1)
        V = ca.MX.sym("V", nv)
        T = ca.MX.sym("T") if free_T else None
        frac_k, cum_k = ca.MX.sym("frac"), ca.MX.sym("cum")
        lam_res = ca.MX.sym("lam_res", nx * d)
        lam_b = ca.MX.sym("lam_b", nb * d)
        coef = ca.MX.sym("coef", self.n_terms)
        track = ca.MX.sym("track")  # lam_f * (1 - s) * rho
        xi = ca.vertcat(ca.vec(X), V, T) if free_T else ca.vertcat(ca.vec(X), V)
        H = ca.MX(xi.numel(), xi.numel())
        S = self.scheme
        for j, P in zip(range(1, d + 1), self._point_maps(), strict=True):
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
            )
            H += Pd.T @ Hj @ Pd
        nX = nx * (d + 1)
        eye_X = ca.DM(ca.Sparsity.diag(nX, xi.numel()), 1.0)
        H += 2 * track * (eye_X.T @ eye_X)
        H = ca.triu(H)
        ins = [X, V] + ([T] if free_T else []) + [frac_k, cum_k, lam_res, lam_b, coef, track]
        Hk = ca.Function("interval_hessian", ins, [H])
        sp_local = H.sparsity()
        r_loc, c_loc = (np.asarray(a) for a in sp_local.get_triplet())
        # global index of each local variable, per interval
        gidx = []
        for k in range(N):
            g_k = list(self.X_index[k].T.ravel()) + list(self.V_index[k])  # vec(X) is column-major
            if free_T:
                g_k.append(self.T_index)
            gidx.append(np.asarray(g_k))
        rows = np.concatenate([np.minimum(g[r_loc], g[c_loc]) for g in gidx])
        cols = np.concatenate([np.maximum(g[r_loc], g[c_loc]) for g in gidx])
        keys = cols.astype(np.int64) * self.n_w + rows
        uniq, pos = np.unique(keys, return_inverse=True)  # sorted by (col, row): CasADi order
        sp_global = _sparsity(self.n_w, self.n_w, uniq % self.n_w, uniq // self.n_w)
        A = ca.DM(_sparsity(len(uniq), len(keys), pos, np.arange(len(keys))), 1.0)
        w = ca.MX.sym("w", self.n_w)
        p = ca.MX.sym("p", self.n_P)
        lam_f = ca.MX.sym("lam_f")
        lam_g = ca.MX.sym("lam_g", self.lbg.size)
        sol = self.unpack_symbolic(w)
        blk = {b.name: b for b in self.blocks}
        b0 = blk["collocation"]
        LR = ca.reshape(lam_g[b0.start : b0.start + b0.size], nx * d, N)
        if self.n_bounded:
            bb = blk["output_bounds"]
            LB = ca.reshape(lam_g[bb.start : bb.start + bb.size], self.n_bounded * d, N)
        else:
            LB = ca.MX(0, N)
        C = ca.repmat(lam_f * p[0] * ca.DM(self._term_weights), 1, N) if self.n_terms else ca.MX(0, N)
        TR = ca.repmat(lam_f * (1 - p[0]) * p[1], 1, N)
        fr = ca.DM(self.fractions).T
        cu = ca.DM(np.concatenate([[0.0], np.cumsum(self.fractions)[:-1]])).T
        args = (
            [sol["X"], sol["V"]]
            + ([ca.repmat(w[self.T_index], 1, N)] if free_T else [])
            + [fr, cu, LR, LB, C, TR]
        )
        blocks = self._mapped(Hk)(*args)
        H_global = ca.MX(sp_global, ca.mtimes(A, blocks.nz[:]))
        return ca.Function(
            "hess_lag",
            [w, p, lam_f, lam_g],
            [H_global],
            ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )

    def structured_jacobian(self) -> ca.Function:
        """Constraint Jacobian assembled from one SX Jacobian per interval.

        The rows of the collocation residuals and output bounds of interval ``k``
        depend on that interval's nodes, decisions and the horizon only; every other
        constraint is linear, so its rows are a constant matrix.
        """
        nx, nv, d, N = self.nx, self.nv, self.d, self.N
        free_T = self.T_index is not None
        # Jacobian of one point's residual and bounds in its own variables z, mapped to
        # the interval's variables through the constant P_j
        z, _, (frac, cum, tj), res_z, b_z, _ = self._point_pieces()
        if "jacobian" not in self.point_kernels:
            self.point_kernels["jacobian"] = self._kernel(
                ca.Function(
                    "point_jacobian",
                    [z, frac, cum, tj],
                    [ca.jacobian(res_z, z), ca.jacobian(b_z, z) if self.n_bounded else ca.SX(0, z.numel())],
                    {"cse": True},
                )
            )
        Jz = self.point_kernels["jacobian"]
        X = ca.MX.sym("X", nx, d + 1)
        V = ca.MX.sym("V", nv)
        T = ca.MX.sym("T") if free_T else None
        frac_k, cum_k = ca.MX.sym("frac"), ca.MX.sym("cum")
        xi = ca.vertcat(ca.vec(X), V, T) if free_T else ca.vertcat(ca.vec(X), V)
        rows_r, rows_b = [], []
        for j, P in zip(range(1, d + 1), self._point_maps(), strict=True):
            Pd = ca.DM(ca.sparsify(ca.DM(P)))
            Jr, Jb = Jz(Pd @ xi, frac_k, cum_k, self.scheme.points[j])
            rows_r.append(Jr @ Pd)
            rows_b.append(Jb @ Pd)
        Jloc = ca.vertcat(*rows_r, *rows_b)
        ins = [X, V] + ([T] if free_T else []) + [frac_k, cum_k]
        Jk = ca.Function("interval_jacobian", ins, [Jloc])
        r_loc, c_loc = (np.asarray(a) for a in Jloc.sparsity().get_triplet())
        blk = {b.name: b for b in self.blocks}
        nres, nb = nx * d, self.n_bounded * d
        rows, cols = [], []
        for k in range(N):
            g_k = list(self.X_index[k].T.ravel()) + list(self.V_index[k]) + ([self.T_index] if free_T else [])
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
        # constant part: the Jacobian of the linear constraints (evaluated once)
        w = self.nlp["x"]
        nonlinear_rows = np.zeros(self.lbg.size, bool)
        nonlinear_rows[np.unique(rows_nl)] = True
        for name in ("collocation", "output_bounds"):
            if name in blk:
                b = blk[name]
                nonlinear_rows[b.start : b.start + b.size] = True
        lin_idx = np.nonzero(~nonlinear_rows)[0]
        Jlin = ca.Function("jlin", [w], [ca.jacobian(self.nlp["g"][lin_idx.tolist()], w)])(np.zeros(self.n_w))
        Jlin = ca.DM(Jlin)
        lr, lc = (np.asarray(a) for a in Jlin.sparsity().get_triplet())
        lv = np.asarray(Jlin.nonzeros())
        rows_all = np.concatenate([rows_nl, lin_idx[lr]])
        cols_all = np.concatenate([cols_nl, lc])
        keys = cols_all.astype(np.int64) * self.lbg.size + rows_all
        uniq, pos = np.unique(keys, return_inverse=True)
        m = self.lbg.size
        sp = _sparsity(m, self.n_w, uniq % m, uniq // m)
        n_nl = len(rows_nl)
        A = ca.DM(_sparsity(len(uniq), n_nl, pos[:n_nl], np.arange(n_nl)), 1.0)
        c0 = np.zeros(len(uniq))
        np.add.at(c0, pos[n_nl:], lv)
        wm = ca.MX.sym("w", self.n_w)
        p = ca.MX.sym("p", self.n_P)
        sol = self.unpack_symbolic(wm)
        fr = ca.DM(self.fractions).T
        cu = ca.DM(np.concatenate([[0.0], np.cumsum(self.fractions)[:-1]])).T
        args = [sol["X"], sol["V"]] + ([ca.repmat(wm[self.T_index], 1, N)] if free_T else []) + [fr, cu]
        blocks = self._mapped(Jk)(*args)
        J = ca.MX(sp, ca.mtimes(A, blocks.nz[:]) + ca.DM(c0))
        g = ca.Function("g", [w], [self.nlp["g"]])(wm)
        return ca.Function("jac_g", [wm, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    def unpack_symbolic(self, w: ca.MX) -> dict[str, ca.MX]:
        """Node matrices of a symbolic NLP vector: ``X`` (nx x N(d+1)), ``V`` (nv x N)."""
        Xs = [
            ca.reshape(
                w[int(self.X_index[k][0, 0]) : int(self.X_index[k][0, 0]) + self.nx * (self.d + 1)],
                self.nx,
                self.d + 1,
            )
            for k in range(self.N)
        ]
        Vs = [
            w[int(self.V_index[k][0]) : int(self.V_index[k][0]) + self.nv] if self.nv else ca.MX(0, 1)
            for k in range(self.N)
        ]
        return {"X": ca.horzcat(*Xs), "V": ca.horzcat(*Vs)}

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        spec = self.spec
        lbw, ubw = np.full(self.n_w, -np.inf), np.full(self.n_w, np.inf)
        if self.T_index is not None:
            lbw[0] = spec.horizon.lower / self.time_scale
            ubw[0] = spec.horizon.upper / self.time_scale
        state_lo = np.full(self.nx, -np.inf)
        state_hi = np.full(self.nx, np.inf)
        v_lo, v_hi = np.full(self.nv, -np.inf), np.full(self.nv, np.inf)
        for b in spec.bounds:
            if b.name in self.state_names:
                i, s = self.state_names.index(b.name), self.si(self.state_quantity(b.name))
                state_lo[i], state_hi[i] = b.lower / s, b.upper / s
            elif b.name in self.decision_names:
                i, s = self.decision_names.index(b.name), self.si(self.chains.quantity(b.name))
                v_lo[i], v_hi[i] = b.lower / s, b.upper / s
        for k in range(self.N):
            for j in range(self.d + 1):
                lbw[self.X_index[k][:, j]] = state_lo
                ubw[self.X_index[k][:, j]] = state_hi
            lbw[self.V_index[k]] = v_lo
            ubw[self.V_index[k]] = v_hi
        lbw[self.XN_index] = state_lo
        ubw[self.XN_index] = state_hi
        return lbw, ubw

    # -- packing -------------------------------------------------------------------
    def pack(self, guess: Guess) -> np.ndarray:
        w = np.zeros(self.n_w)
        if self.T_index is not None:
            w[0] = guess.T
        for k in range(self.N):
            w[self.X_index[k]] = guess.X[k]
            w[self.V_index[k]] = guess.V[k]
        w[self.XN_index] = guess.XN
        return np.clip(w, self.lbw, self.ubw)

    def unpack(self, w: np.ndarray) -> Guess:
        w = np.asarray(w, float).ravel()
        T = w[0] if self.T_index is not None else self.spec.horizon.fixed / self.time_scale
        X = np.stack([w[self.X_index[k]] for k in range(self.N)])
        V = np.stack([w[self.V_index[k]] for k in range(self.N)]) if self.nv else np.zeros((self.N, 0))
        return Guess(X=X, XN=w[self.XN_index], V=V, T=float(T))

    def boundary_index(self, fraction: float) -> int:
        """Index ``k`` of the interval boundary nearest ``fraction`` of the horizon
        (``0``: the start, ``N``: the end)."""
        if self.spec.collocation.grid is None:
            return int(round(fraction * self.N))
        edges = np.concatenate([[0.0], np.cumsum(self.fractions)])
        return int(np.argmin(np.abs(edges - fraction)))

    def node_times(self, T: float) -> np.ndarray:
        """Dimensionless times of every node, shape ``(N, d + 1)``."""
        starts = T * np.concatenate([[0.0], np.cumsum(self.fractions)[:-1]])
        return starts[:, None] + T * self.fractions[:, None] * self.scheme.points[None, :]

    def violations(self, g: np.ndarray, top: int = 5) -> list[tuple[str, float]]:
        """The worst-violated constraints by name."""
        g = np.asarray(g, float).ravel()
        viol = np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0)
        out = []
        for i in np.argsort(-viol)[:top]:
            if viol[i] <= 0:
                break
            out.append((self.constraint_name(int(i)), float(viol[i])))
        return out

    def constraint_name(self, i: int) -> str:
        for b in self.blocks:
            if b.start <= i < b.start + b.size:
                r = i - b.start
                if b.name == "collocation":
                    per = self.nx * self.d
                    k, r2 = divmod(r, per)
                    j, s = divmod(r2, self.nx)
                    return f"collocation[interval {k}, point {j + 1}, state {self.state_names[s]}]"
                if b.name == "continuity":
                    k, s = divmod(r, self.nx)
                    return f"continuity[interval {k}, state {self.state_names[s]}]"
                if b.name == "periodicity":
                    return f"periodicity[{self.state_names[r]}]"
                if b.name == "output_bounds":
                    per = self._nb * self.d
                    k, r2 = divmod(r, per)
                    j, s = divmod(r2, self._nb)
                    return f"bound {self.bound_labels[s]} [interval {k}, point {j + 1}]"
                return b.name
        return f"constraint {i}"

    @property
    def size(self) -> dict[str, int]:
        return {"variables": self.n_w, "constraints": int(self.lbg.size)}


def guess_from_samples(tr: Transcription, T: float, sample) -> Guess:
    """Guess from a function ``sample(tau) -> (x, v)`` of dimensionless time."""
    times = tr.node_times(T)
    X = np.zeros((tr.N, tr.nx, tr.d + 1))
    V = np.zeros((tr.N, tr.nv))
    for k in range(tr.N):
        for j in range(tr.d + 1):
            X[k, :, j], vv = sample(times[k, j])
            if j == 0:
                V[k] = vv
    XN, _ = sample(T)
    return Guess(X=X, XN=XN, V=V, T=T)
