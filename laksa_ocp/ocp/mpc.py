"""A tracking NMPC that flies an optimal orbit within actuator and path limits.

Formulation
-----------
Every sample time ``ts`` the controller solves, over ``N`` samples ahead of ``t``::

    min  sum_k  |x_k - x*(t_k)|^2_{hQ} + |v_k - v*(t_k)|^2_{hR} + rho' s_k + |s_k|^2_{W}
         + |x_N - x*(t_N)|^2_{P(t_N)}
    s.t. x_0 = measured state,   x_{k+1} = Phi(t_k, x_k, v_k)   (Radau collocation),
         decisions within their bounds,
         g(t_k, x_k, v_k) + s_k >= 0,  s_k >= 0   (states and outputs, softened),

on the orbit's model with its nominal parameters: ``x = [y; z_free]`` the flown state
of the optimal law, ``v`` the free decisions (the highest control derivatives) held
over each sample, ``x*``, ``v*`` the optimal orbit, ``Q``, ``R`` the orbit-scaled
weights of the TV-LQR (:func:`~laksa_ocp.ocp.tvlqr.lqr_weights`) and ``P`` the
periodic solution of the discrete Riccati recursion of the same costs along the orbit
(:func:`periodic_riccati`): the terminal cost is the LQR cost-to-go, so a short
horizon behaves like the infinite one near the orbit.

Solver: real-time iteration
---------------------------
One SQP iteration per sample (Diehl's real-time iteration): the shifted previous
solution is linearised (:class:`~laksa_ocp.ocp.mpc_model.PredictionModel`: one
compiled kernel call for all samples, the lifted collocation condensed per sample),
the Gauss-Newton QP is solved once, with the measured state entering as the bound on
``x_0``. The QP solver is a CasADi ``conic`` plugin; the default, HPIPM, exploits the
stage structure (Riccati-based interior point), which the layout here follows
(``[x_0 u_0 x_1 u_1 ... x_N]`` with ``u_k = [v_k; s_k]``, the rows ``[gap_k; margins_k]``
stage by stage). ``bench/bench_mpc.py --solvers`` times the alternatives: on
``kite_surf/optimal_steering`` (N = 10, ts = T/64, half a nominal period; CPU per step,
mean/max, on a shared two-core machine) HPIPM took 13.4/20.5 ms, PIQP 11.6/18.6 ms,
DAQP 63/84 ms, qpOASES 69/112 ms and OSQP 189/493 ms (6 of 32 steps failed). HPIPM and
PIQP are tied there; HPIPM, the stage-structured solver the layout is built for, is the
default and PIQP (``qp_solver="piqp"``) the alternative. FATROP, given the same stage
structure, did not converge and is not offered. A full warm-started IPOPT solve per
step was not measured: one real-time iteration already takes about 4 % of ts.

Failures
--------
Every step reports a status (:class:`MpcStep`). When the QP fails (infeasible, iteration
limit, non-finite result) the controller applies the decision its previous plan had
for this instant (the shifted solution, clipped to the decision bounds; the orbit's
decision if there is no plan yet) and says so (``fallback``): the flight goes on.

The QP cannot be infeasible: only the decisions are bounded hard (a box that contains
the current iterate), ``x_0`` is fixed and every state or output bound has its slack,
priced by an exact L1 penalty (``slack_weight``, 1e3 per unit of the scaled margin, a
margin of 1 being the signal's whole excursion along the orbit; an exact penalty keeps
the linearised bound whenever it can be kept, as long as the weight exceeds the
bound's multiplier, and the tracking cost near the orbit is orders of magnitude
smaller) plus a small quadratic term (``slack_quadratic``) that keeps the QP's Hessian
positive definite. On the disturbed crosswind flight of ten periods the plan's slacks
stayed below 1e-14 on the steps sampled: the plant's bound violations there come from
the gust the model does not know, between and beyond the predicted samples, not from
the QP trading a bound away. A failure is the solver's: on the disturbed
crosswind flight every failed QP was HPIPM's iteration limit, reached after the plan
had already left the orbit, driven there by the disturbance estimate (see
:attr:`MpcOptions.disturbance_gain`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .mpc_model import ConstraintSet, PredictionModel, constraint_set, prediction_model
from .reference import OptimalOrbit
from .tvlqr import LqrOptions, lqr_weights

#: QP solvers of the CasADi wheel that the controller knows how to set up
QP_SOLVERS = ("hpipm", "piqp", "osqp", "qpoases", "daqp", "proxqp")
#: HPIPM's return codes (``hpipm_common.h``)
HPIPM_STATUS = {0: "success", 1: "max_iter", 2: "min_step", 3: "nan_sol", 4: "inconsistent_equalities"}
#: largest collocation residual of a sample whose end gives a disturbance estimate
RESIDUAL_TOL = 1e-6


@dataclass(frozen=True)
class MpcOptions:
    """Horizon, sampling, weights and solver of the tracking NMPC.

    Attributes
    ----------
    horizon
        ``N``: samples predicted ahead, >= 1.
    sample_time
        ``ts`` [s]: the decisions are held over each sample. ``None``: 1/64 of the
        orbit's period.
    degree
        Radau collocation points per sample (2: third order, 3: fifth order).
    weights
        Orbit-scaled state and decision weights, as for the TV-LQR (only
        ``state_weight``, ``input_weight``, ``state_weights``, ``state_scales`` and
        ``decision_scales`` are used).
    slack_weight, slack_quadratic
        Linear (exact penalty) and quadratic cost of the slack of a softened
        constraint, per unit of its scaled margin.
    qp_solver
        One of :data:`QP_SOLVERS`.
    qp_options
        Options of that plugin, merged over the defaults of :func:`qp_plugin_options`.
    cost_scale
        Factor on the whole objective inside the QP (the solution does not depend on
        it): it sets how tight the solvers' absolute stationarity tolerances are. Near
        the orbit the QP's gradient is small; at 1 HPIPM stopped 2 % (of the state
        scales) away from the solution there, at 100 within 1e-7.
    compiled
        Compile the prediction kernels to C (cached).
    warm_iterations
        SQP iterations at the first step (from the orbit as initial guess).
    iterations
        SQP iterations at the later steps (1: the real-time iteration).
    disturbance_gain
        ``alpha`` of the sample disturbance estimate (offset-free tracking): after each
        sample the prediction error ``e = x_measured - Phi(x_previous, v_applied)`` of
        the nominal model updates ``d <- (1 - alpha) d + alpha e``, and every predicted
        sample adds ``d``. On a stiff state the error is the shift of its quasi-static
        value, on a slow one the integral of an acceleration error over the sample:
        both are what a constant ``d`` per sample reproduces. 0 switches it off.
        Which is better depends on the disturbance, measured with ``bench/bench_mpc.py``
        at 1.5x the decision peaks under ``shear_gust`` and a 10 % lift-slope error:
        on ``kite_flex/crosswind_pumping`` ``alpha = 1`` extrapolates a gust-driven
        error (which reverses within the horizon) over all N samples, the plan leaves
        the orbit (the collocation residual at the linearisation point grows 8 -> 9e5
        in four steps), HPIPM then stops at its iteration limit and the flight crashes
        after 0.28 periods, while with 0 every QP solves and ten periods complete; on
        ``kite_surf/optimal_steering``'s re-planned orbit under the shear and the lift
        error alone (no gust) the steady offset needs it: with 0 the flight crashes
        after 0.5 periods, with 1 a period completes with every QP solved.
    riccati_tol, riccati_periods
        Periodicity tolerance and most periods of the discrete Riccati sweep of the
        terminal cost.
    """

    horizon: int = 10
    sample_time: float | None = None
    degree: int = 2
    weights: LqrOptions = field(default_factory=LqrOptions)
    slack_weight: float = 1e3
    slack_quadratic: float = 1e2
    qp_solver: str = "hpipm"
    qp_options: Mapping[str, Any] = field(default_factory=dict)
    cost_scale: float = 100.0
    compiled: bool = True
    warm_iterations: int = 5
    iterations: int = 1
    disturbance_gain: float = 1.0
    riccati_tol: float = 1e-9
    riccati_periods: int = 200

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")
        if self.sample_time is not None and not self.sample_time > 0:
            raise ValueError(f"sample_time must be > 0 s, got {self.sample_time}")
        if self.degree < 1:
            raise ValueError(f"degree must be >= 1, got {self.degree}")
        if self.qp_solver not in QP_SOLVERS:
            raise ValueError(f"qp_solver must be one of {QP_SOLVERS}, got {self.qp_solver!r}")
        if self.slack_weight < 0 or self.slack_quadratic <= 0 or self.cost_scale <= 0:
            raise ValueError("need slack_weight >= 0, slack_quadratic > 0 and cost_scale > 0")
        if (
            self.warm_iterations < 1
            or self.iterations < 1
            or self.riccati_periods < 1
            or self.riccati_tol <= 0
        ):
            raise ValueError("need warm_iterations >= 1, riccati_periods >= 1, riccati_tol > 0")


@dataclass(frozen=True)
class MpcStep:
    """What one sampling instant of the controller did.

    Attributes
    ----------
    tau
        Time of the sample (tau).
    decision
        The free decisions applied over the sample (dimensionless).
    status
        ``"solved"``, or why the QP failed: ``"qp_failed: <solver status>"`` (HPIPM's
        code with its name, e.g. ``"qp_failed: 1 (max_iter)"``), ``"non_finite"``.
    fallback
        ``None`` when the QP's decision is applied; ``"shifted_plan"`` (the previous
        solution's decision for this instant) or ``"orbit"`` (the optimal decision, no
        plan yet) otherwise.
    wall_s, cpu_s
        Wall and process CPU time of the step (linearisation, QP, update) [s].
    qp_iterations
        Iterations the QP solver reported (-1 if it reports none).
    max_slack
        Largest slack of the softened constraints in the plan (scaled margin units;
        0 when every predicted margin holds).
    residual
        Largest collocation residual at the linearisation point.
    """

    tau: float
    decision: np.ndarray
    status: str
    fallback: str | None
    wall_s: float
    cpu_s: float
    qp_iterations: int = -1
    max_slack: float = 0.0
    residual: float = 0.0

    @property
    def ok(self) -> bool:
        return self.fallback is None


def qp_plugin_options(solver: str, layout: dict[str, Any]) -> dict[str, Any]:
    """Default CasADi ``conic`` options of ``solver`` for the controller's QP
    (``layout``: ``N``, ``nx``, ``nu``, ``ng`` of the stage structure)."""
    base: dict[str, Any] = {"error_on_fail": False}
    if solver == "hpipm":
        tol = 1e-7
        hp = {"iter_max": 100, "mode": "robust", "mu0": 1e2}
        hp.update({k: tol for k in ("res_g_max", "res_b_max", "res_d_max", "res_m_max")})
        return {**base, **layout, "hpipm": hp}
    if solver == "osqp":
        return {
            **base,
            "osqp": {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 20000, "polish": True},
        }
    if solver == "qpoases":
        return {**base, "printLevel": "none", "sparse": True}
    if solver == "daqp":
        return base
    if solver == "piqp":
        return {**base, "piqp": {"verbose": False}}
    return base


@dataclass
class _Layout:
    """Positions of the stage blocks in the QP's variables and rows: variables
    ``[x_0 v_0 | x_1 v_1 s_1 | ... | x_{N-1} v_{N-1} s_{N-1} | x_N]``, rows
    ``[gap_0 | gap_1 margins_1 | ... | gap_{N-1} margins_{N-1}]`` (the margins of the
    measured ``x_0`` cannot be changed, those of ``x_N`` are left to the terminal cost)."""

    N: int
    nx: int
    nv: int
    nm: int

    def __post_init__(self) -> None:
        N, nx, nv, nm = self.N, self.nx, self.nv, self.nm
        self.ns = [0] + [nm] * (N - 1)
        x_at, v_at, s_at, gap_at, con_at = [], [], [], [], []
        col = row = 0
        for k in range(N):
            x_at.append(col)
            v_at.append(col + nx)
            s_at.append(col + nx + nv)
            col += nx + nv + self.ns[k]
            gap_at.append(row)
            con_at.append(row + nx)
            row += nx + self.ns[k]
        x_at.append(col)
        self.n_w, self.n_g = col + nx, row
        #: index arrays: x (N+1, nx), v (N, nv), s (N-1, nm), gap rows (N, nx), margin rows (N-1, nm)
        self.ix = np.array(x_at)[:, None] + np.arange(nx)[None, :]
        self.iv = np.array(v_at)[:, None] + np.arange(nv)[None, :]
        self.is_ = np.array(s_at[1:], int).reshape(-1, 1) + np.arange(nm)[None, :]
        self.igap = np.array(gap_at)[:, None] + np.arange(nx)[None, :]
        self.icon = np.array(con_at[1:], int).reshape(-1, 1) + np.arange(nm)[None, :]

    def hpipm(self) -> dict[str, Any]:
        return {
            "N": self.N,
            "nx": [self.nx] * (self.N + 1),
            "nu": [*(self.nv + s for s in self.ns), 0],
            "ng": [*self.ns, 0],
        }


def _ccs(n_rows: int, n_cols: int, rows: np.ndarray, cols: np.ndarray) -> tuple[ca.Sparsity, np.ndarray]:
    """Sparsity of the triplets and the permutation taking triplet values to its
    column-compressed nonzeros."""
    order = np.lexsort((rows, cols))
    counts = np.bincount(cols, minlength=n_cols)
    colind = np.concatenate([[0], np.cumsum(counts)]).astype(int)
    sp = ca.Sparsity(n_rows, n_cols, colind.tolist(), rows[order].astype(int).tolist())
    return sp, order


class TrackingMpc:
    """Real-time-iteration NMPC tracking an optimal orbit (see the module notes).

    Parameters
    ----------
    orbit
        The optimal orbit (its model and parameters are the controller's).
    options
        Horizon, sampling, weights, solver.
    bounds
        Declared bounds (SI :class:`~laksa_ocp.ocp.spec.Bound`), e.g.
        ``problem.ocp.spec.bounds``.
    limits
        ``(lower, upper)`` of every decision (dimensionless), e.g. actuator limits;
        intersected with the declared decision bounds.
    """

    def __init__(
        self,
        orbit: OptimalOrbit,
        options: MpcOptions | None = None,
        bounds: Sequence[Any] = (),
        limits: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        t_build = time.perf_counter()
        self.orbit = orbit
        self.options = o = options or MpcOptions()
        self.bounds = tuple(bounds)
        self.constraints: ConstraintSet = constraint_set(orbit, bounds, limits)
        self.model: PredictionModel = prediction_model(orbit, self.constraints, o.degree, compiled=o.compiled)
        ts = o.sample_time if o.sample_time is not None else orbit.period * orbit.time_scale / 64
        self.sample_time = float(ts)
        self.h = self.sample_time / orbit.time_scale
        self.N = N = o.horizon
        nx, nv, nm = self.model.nx, self.model.nv, self.constraints.n_margins
        self.layout = lay = _Layout(N, nx, nv, nm)
        self.Q, self.R = lqr_weights(orbit, o.weights)
        self.terminal_grid, self.terminal_P, self.riccati_periods, self.riccati_change = periodic_riccati(
            self.model, self.h, self.Q, self.R, tol=o.riccati_tol, max_periods=o.riccati_periods
        )
        self._build_patterns()
        opts = qp_plugin_options(o.qp_solver, lay.hpipm())
        opts = {**opts, **dict(o.qp_options)}
        self.qp = ca.conic("mpc_qp", o.qp_solver, {"h": self.H_sp, "a": self.A_sp}, opts)
        self.build_s = time.perf_counter() - t_build
        self.reset()

    # -- QP structure ------------------------------------------------------------------
    def _build_patterns(self) -> None:
        """Sparsity of the QP matrices and the maps from the stage blocks to their
        nonzeros. The QP's variables are scaled (states by the orbit's state scales,
        decisions by their largest optimal magnitude) so that they are O(1)."""
        lay, N, nx, nm = self.layout, self.layout.N, self.layout.nx, self.layout.nm
        ix, iv, is_, igap, icon = lay.ix, lay.iv, lay.is_, lay.igap, lay.icon
        bc = np.broadcast_arrays
        blocks = [
            bc(igap[:, :, None], ix[:-1, None, :]),  # A_k
            bc(igap[:, :, None], iv[:, None, :]),  # B_k
            (igap, ix[1:]),  # -I
            bc(icon[:, :, None], ix[1:-1, None, :]),  # margin Jacobians in x_k
            bc(icon[:, :, None], iv[1:, None, :]),  # ... in v_k
            (icon, is_),  # slacks
        ]
        rows = np.concatenate([r.ravel() for r, _ in blocks])
        cols = np.concatenate([c.ravel() for _, c in blocks])
        self.A_sp, self._A_order = _ccs(lay.n_g, lay.n_w, rows, cols)
        term = bc(ix[-1][:, None], ix[-1][None, :])
        diag = np.concatenate([ix[:-1].ravel(), iv.ravel(), is_.ravel()])
        self.H_sp, self._H_order = _ccs(
            lay.n_w, lay.n_w, np.concatenate([diag, term[0].ravel()]), np.concatenate([diag, term[1].ravel()])
        )
        o = self.orbit
        self.Sx = np.where(o.state_scales() > 1e-12, o.state_scales(), 1.0)
        self.Sv = o.decision_scales()
        h = self.h
        f = self.options.cost_scale
        self._qx = f * 2 * h * np.diag(self.Q) * self.Sx**2  # scaled stage weights
        self._rv = f * 2 * h * np.diag(self.R) * self.Sv**2
        self._H_diag = np.concatenate(
            [
                np.tile(self._qx, N),
                np.tile(self._rv, N),
                np.full((N - 1) * nm, f * self.options.slack_quadratic),
            ]
        )
        self._A_const = (-np.ones(N * nx), np.ones((N - 1) * nm))

    # -- state of the controller -----------------------------------------------------------
    def reset(self) -> None:
        """Forget the plan: the next :meth:`step` starts from the orbit."""
        self._t: float | None = None
        self._prepared = False
        self.X = self.V = self.K = self.S = None
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None
        self.disturbance = np.zeros(self.layout.nx)

    def reference(self, tau0: float) -> tuple[np.ndarray, np.ndarray]:
        """Orbit states at the ``N + 1`` sample instants from ``tau0`` and decisions at
        the middle of the ``N`` samples (free ones)."""
        o, h = self.orbit, self.h
        idx, dec = o.flown_indices, o.free_decisions
        xr = np.array([o.x(tau0 + k * h)[idx] for k in range(self.N + 1)])
        vr = np.array([o.v(tau0 + (k + 0.5) * h)[dec] for k in range(self.N)])
        return xr, vr

    def terminal_weight(self, tau: float) -> np.ndarray:
        """The periodic Riccati matrix at ``tau`` (linear between its grid points)."""
        T, grid, P = self.orbit.period, self.terminal_grid, self.terminal_P
        tm = float(tau) - T * np.floor(float(tau) / T)
        i = min(int(np.searchsorted(grid, tm, side="right") - 1), len(grid) - 1)
        t0, t1 = grid[i], (grid[i + 1] if i + 1 < len(grid) else T)
        w = (tm - t0) / (t1 - t0) if t1 > t0 else 0.0
        return (1 - w) * P[i] + w * P[(i + 1) % len(grid)]

    def _clip(self, V: np.ndarray) -> np.ndarray:
        c = self.constraints
        return np.clip(V, c.decision_lower, c.decision_upper)

    def _initialise(self, tau: float, x: np.ndarray) -> None:
        xr, vr = self.reference(tau)
        self.X = xr.copy()
        self.X[0] = x
        self.V = self._clip(vr)
        taus = tau + self.h * np.arange(self.N)
        self.K = self.model.initial_values(taus, self.h, self.X[:-1])
        self.S = np.zeros((self.N, self.layout.nm))

    def _shift(self, tau: float) -> None:
        """Move the plan one sample on; the new last sample from the orbit, offset by
        the plan's deviation at its end."""
        X, V, K, S = self.X, self.V, self.K, self.S
        o, h, N = self.orbit, self.h, self.N
        idx, dec = o.flown_indices, o.free_decisions
        X[:-1], V[:-1], K[:-1], S[:-1] = X[1:].copy(), V[1:].copy(), K[1:].copy(), S[1:].copy()
        t_last = tau + (N - 1) * h
        offset = X[N - 1] - o.x(t_last)[idx]
        X[N] = o.x(t_last + h)[idx] + offset
        V[N - 1] = self._clip(o.v(t_last + 0.5 * h)[dec][None, :])[0]
        K[N - 1] = self.model.initial_values(np.array([t_last]), h, X[N - 1 : N])[0]
        S[N - 1] = 0.0

    # -- one step ------------------------------------------------------------------------
    def prepare(self, tau: float, x: np.ndarray) -> str:
        """Start the plan at ``tau`` from the measured flown state ``x``: the orbit as
        initial guess, then :attr:`MpcOptions.warm_iterations` SQP iterations (the
        controller's start-up, before the first sampling instant). A following
        :meth:`step` at the same ``tau`` does one iteration from there.

        Returns
        -------
        str
            The status of the last iteration (``"solved"`` or why it failed).
        """
        x = self._checked(x)
        self._initialise(tau, x)
        status = "solved"
        for _ in range(self.options.warm_iterations):
            status, _, _ = self._iterate(tau, x)
            if status != "solved":
                break
        self._t, self._prepared = float(tau), status == "solved"
        return status

    def _checked(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, float).ravel()
        if x.size != self.layout.nx:
            raise ValueError(f"x has {x.size} entries, the flown state has {self.layout.nx}")
        return x

    def step(self, tau: float, x: np.ndarray) -> MpcStep:
        """The decisions to hold over ``[tau, tau + h]`` from the measured flown state
        ``x`` (dimensionless, ``[y; z_free]``).

        The plan is shifted when ``tau`` is one sample after the previous call, taken
        as it is after :meth:`prepare` at the same ``tau``, and restarted from the
        orbit (with :attr:`MpcOptions.warm_iterations` iterations) otherwise.
        """
        w0, c0 = time.perf_counter(), time.process_time()
        x = self._checked(x)
        same = self._t is not None and self._prepared and abs(tau - self._t) <= 1e-12 * max(1.0, abs(tau))
        fresh = not same and (self._t is None or abs(tau - (self._t + self.h)) > 1e-9 * max(1.0, abs(tau)))
        if same:
            iterations = self.options.iterations
        elif fresh:
            self._initialise(tau, x)
            iterations = self.options.warm_iterations
        else:
            self._update_disturbance(x)
            self._shift(tau)
            iterations = self.options.iterations
        self._prepared = False
        self._t = float(tau)
        status, iters, residual = "solved", -1, 0.0
        for _ in range(iterations):
            status, iters, residual = self._iterate(tau, x)
            if status != "solved":
                break
        if status == "solved":
            v, fallback = self._clip(self.V[:1])[0], None
        elif fresh:
            v = self._clip(self.orbit.v(tau + 0.5 * self.h)[self.orbit.free_decisions][None, :])[0]
            fallback = "orbit"
        else:
            v, fallback = self._clip(self.V[:1])[0], "shifted_plan"
        if fallback is not None:
            self.X[0] = x
        self._last = (float(tau), x.copy(), np.asarray(v, float).copy())
        slack = float(np.max(self.S)) if self.S.size else 0.0
        return MpcStep(
            tau=float(tau),
            decision=v,
            status=status,
            fallback=fallback,
            wall_s=time.perf_counter() - w0,
            cpu_s=time.process_time() - c0,
            qp_iterations=iters,
            max_slack=slack,
            residual=residual,
        )

    def _update_disturbance(self, x: np.ndarray) -> None:
        """Filter the nominal model's error over the last sample into :attr:`disturbance`."""
        alpha = self.options.disturbance_gain
        if alpha == 0.0 or self._last is None:
            return
        t0, x0, v0 = self._last
        _, lin = self.model.solve_samples(np.array([t0]), self.h, x0[None, :], v0[None, :], iterations=8)
        error = x - lin.end[0]
        # a sample whose collocation equations did not converge gives no estimate (after
        # a crash-bound step the unconverged Newton end was 1e3 state scales off)
        if np.all(np.isfinite(error)) and lin.residual <= RESIDUAL_TOL:
            self.disturbance = (1 - alpha) * self.disturbance + alpha * error

    def _iterate(self, tau: float, x: np.ndarray) -> tuple[str, int, float]:
        """One Gauss-Newton SQP iteration at the current plan; updates it on success."""
        lay, N, h, c = self.layout, self.N, self.h, self.constraints
        X, V, K = self.X, self.V, self.K
        Sx, Sv = self.Sx, self.Sv
        taus = tau + h * np.arange(N + 1)
        lin = self.model.linearise(taus[:-1], h, X[:-1], K, V)
        g, gx, gv = self.model.margins(taus[1:N], X[1:N], V[1:])
        A = lin.A * (Sx[None, None, :] / Sx[None, :, None])
        B = lin.B * (Sv[None, None, :] / Sx[None, :, None])
        a_nz = np.concatenate(
            [A.ravel(), B.ravel(), self._A_const[0], (gx * Sx).ravel(), (gv * Sv).ravel(), self._A_const[1]]
        )[self._A_order]
        xr, vr = self.reference(tau)
        P = self.terminal_weight(taus[-1])
        f = self.options.cost_scale
        h_nz = np.concatenate([self._H_diag, 2 * f * (Sx[:, None] * P * Sx[None, :]).ravel()])[self._H_order]
        n_w = lay.n_w
        gvec = np.zeros(n_w)
        gvec[lay.ix[:-1]] = self._qx * (X[:-1] - xr[:-1]) / Sx
        gvec[lay.iv] = self._rv * (V - vr) / Sv
        gvec[lay.is_] = f * self.options.slack_weight
        gvec[lay.ix[-1]] = 2 * f * Sx * (P @ (X[N] - xr[N]))
        lbx, ubx = np.full(n_w, -np.inf), np.full(n_w, np.inf)
        lbx[lay.ix[0]] = ubx[lay.ix[0]] = (x - X[0]) / Sx
        lbx[lay.iv] = (c.decision_lower - V) / Sv
        ubx[lay.iv] = (c.decision_upper - V) / Sv
        lbx[lay.is_], ubx[lay.is_] = 0.0, np.inf
        lba, uba = np.empty(lay.n_g), np.empty(lay.n_g)
        lba[lay.igap] = uba[lay.igap] = -(lin.end + self.disturbance - X[1:]) / Sx
        lba[lay.icon], uba[lay.icon] = -g, np.inf
        try:
            sol = self.qp(
                h=ca.DM(self.H_sp, h_nz), g=gvec, a=ca.DM(self.A_sp, a_nz), lba=lba, uba=uba, lbx=lbx, ubx=ubx
            )
        except RuntimeError as exc:  # a plugin that raises despite error_on_fail
            return f"qp_failed: {str(exc).strip().splitlines()[-1][:120]}", -1, lin.residual
        stats = self.qp.stats()
        iters = int(stats.get("iter_count", stats.get("iterations", -1)) or -1)
        if not stats.get("success", False):
            return f"qp_failed: {_qp_status(self.options.qp_solver, stats)}", iters, lin.residual
        dw = np.asarray(sol["x"]).ravel()
        if not np.all(np.isfinite(dw)):
            return "non_finite", iters, lin.residual
        DX, DV = dw[lay.ix] * Sx, dw[lay.iv] * Sv
        self.X = X + DX
        self.V = V + DV
        self.K = (
            K + lin.dK0 + np.einsum("kij,kj->ki", lin.dKx, DX[:-1]) + np.einsum("kij,kj->ki", lin.dKv, DV)
        )
        self.S = np.zeros((N, lay.nm))
        self.S[1:] = dw[lay.is_]
        return "solved", iters, lin.residual


def _qp_status(solver: str, stats: Mapping[str, Any]) -> str:
    """The QP solver's return status, with HPIPM's code named (``1 (max_iter)``)."""
    code = stats.get("return_status", "unknown")
    if solver == "hpipm" and isinstance(code, int) and code in HPIPM_STATUS:
        return f"{code} ({HPIPM_STATUS[code]})"
    return str(code)


def periodic_riccati(
    model: PredictionModel,
    h: float,
    Q: np.ndarray,
    R: np.ndarray,
    *,
    tol: float = 1e-9,
    max_periods: int = 200,
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """Periodic solution of the discrete Riccati recursion along the orbit.

    The orbit's period is split into ``M = round(T / h)`` samples of ``T / M``; the
    collocation step is linearised at the orbit (``A_i``, ``B_i`` at ``x*(t_i)``,
    ``v*`` at the sample middle, collocation values Newton-solved there) and

        P_i = hQ + A_i' P_{i+1} A_i - A_i' P_{i+1} B_i (hR + B_i' P_{i+1} B_i)^-1 B_i' P_{i+1} A_i

    is swept backwards, period after period, until ``P_0`` changes by less than ``tol``
    (relative) over a period: the stabilising periodic solution for a stabilisable,
    detectable periodic pair.

    Returns
    -------
    grid, P, periods, change
        The grid ``t_i`` (tau, ``(M,)``), ``P_i`` ``(M, nx, nx)``, periods swept and
        the last relative change of ``P_0``.
    """
    o = model.orbit
    T = o.period
    M = max(1, int(round(T / h)))
    hp = T / M
    grid = hp * np.arange(M)
    idx, dec = o.flown_indices, o.free_decisions
    X = np.array([o.x(t)[idx] for t in grid])
    V = np.array([o.v(t + 0.5 * hp)[dec] for t in grid])
    _, lin = model.solve_samples(grid, hp, X, V)
    A, B = lin.A, lin.B
    Qd, Rd = hp * Q, hp * R
    P = Qd.copy()
    Ps = np.empty((M, *Q.shape))
    prev, change, periods = None, np.inf, 0
    while periods < max_periods:
        periods += 1
        for i in range(M - 1, -1, -1):
            Ai, Bi = A[i], B[i]
            PB = P @ Bi
            gain = np.linalg.solve(Rd + Bi.T @ PB, PB.T @ Ai)
            P = Qd + Ai.T @ P @ Ai - (Ai.T @ PB) @ gain
            P = (P + P.T) / 2
            Ps[i] = P
        if prev is not None:
            change = float(np.linalg.norm(P - prev) / max(np.linalg.norm(P), 1e-300))
            if change <= tol:
                break
        prev = P.copy()
    return grid, Ps, periods, change
