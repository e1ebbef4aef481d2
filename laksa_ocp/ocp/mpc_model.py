"""The prediction model of the tracking NMPC: the orbit's model discretised on the
sample grid by lifted Radau collocation, with its constrained outputs.

The flown state is the closed-loop state of the optimal law, ``x = [y; z_free]``
(model states and the chain states of the optimised controls), the input the free
decisions ``v`` (the highest control derivatives), held constant over each sample
``[t_k, t_k + h]``. On each sample the state is a Radau collocation polynomial through
``x_k`` and ``d`` collocation values ``K_k = [X_1 ... X_d]``:

    G(K; x_k, v_k) = [ sum_r C_rj X_r - h f(t_k + c_j h, X_j, v_k) ]_j = 0,
    x_{k+1} = X_d        (Radau: the last point is the sample end).

The model is stiff (KiteSurf's lines give an eigenvalue near -280 per tau along the
steering orbit), which is why the steps are implicit: an explicit Runge-Kutta step of
0.1 tau would need ten substeps to stay stable.

The collocation values are *lifted*: the controller keeps ``K_k`` between sampling
instants and linearises ``G`` once per step, condensing it per sample (``dK = m +
M_x dx + M_v dv`` with ``[m M_x M_v] = -G_K^-1 [G G_x G_v]``) into the affine
dynamics ``dx_{k+1} = A_k dx_k + B_k dv_k + c_k`` of the QP. One compiled kernel gives
``G`` and its three Jacobians for all samples at once (``map``).

Constraints come from the problem's declared bounds (see :class:`ConstraintSet`):
decisions and chain states (controls and their rates) are bounded exactly, as they
are linear in the decisions; model states and outputs (tension, alpha, altitude, ...)
become scaled margins ``g(t, x, v) >= 0`` whose linearisation the QP softens with
slacks.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from .native import compile_function
from .reference import OptimalOrbit
from .scheme import CollocationScheme, collocation_scheme


@dataclass(frozen=True)
class ConstraintSet:
    """The bounds the controller enforces, split by how they enter the QP.

    Only the decisions are bounded hard: every bound on a state (the chain states, i.e.
    the controls and their rates, included) or an output is a softened margin, so the
    QP is feasible from any measured state. (Hard bounds on the chain states made it
    infeasible whenever a control or rate ran towards its bound faster than the
    bounded decisions could stop it.)

    Attributes
    ----------
    decision_lower, decision_upper
        Hard bounds on the free decisions (dimensionless): the declared ones,
        intersected with the caller's limits.
    margins
        One entry per softened constraint side: ``(name, component, side, bound SI,
        scale SI)`` with ``side`` ``+1`` for a lower bound (``value - bound >= 0``) and
        ``-1`` for an upper one (``bound - value >= 0``); the margin is divided by
        ``scale``.
    """

    decision_lower: np.ndarray
    decision_upper: np.ndarray
    margins: tuple[tuple[str, int | None, int, float, float], ...] = ()

    @property
    def n_margins(self) -> int:
        return len(self.margins)

    def labels(self) -> list[str]:
        """``name[component] >= bound`` / ``<= bound`` of each margin (SI)."""
        out = []
        for name, comp, side, bound, _ in self.margins:
            full = name if comp is None else f"{name}[{comp}]"
            out.append(f"{full} {'>=' if side > 0 else '<='} {bound:g}")
        return out


def constraint_set(
    orbit: OptimalOrbit,
    bounds: Sequence[Any] = (),
    limits: tuple[np.ndarray, np.ndarray] | None = None,
) -> ConstraintSet:
    """Sort the declared ``bounds`` (SI :class:`~laksa_ocp.ocp.spec.Bound` objects)
    into hard decision bounds and soft margins (states and outputs).

    Parameters
    ----------
    orbit
        The orbit whose flown states and decisions are bounded.
    bounds
        Declared bounds, e.g. ``problem.ocp.spec.bounds``. A bound on a name that is
        neither a flown state, a decision nor a model output is an error.
    limits
        ``(lower, upper)`` per decision (all of them, dimensionless), e.g. the actuator
        limits of a saturated flight; intersected with the declared decision bounds.

    Raises
    ------
    KeyError
        A bound names an unknown variable, or a vector output without a component.
    """
    model, p = orbit.model, orbit.p
    flown = orbit.flown_names
    all_dec = list(orbit.chains.decision_names)
    free = [all_dec[i] for i in orbit.free_decisions]
    v_lo, v_hi = np.full(len(free), -np.inf), np.full(len(free), np.inf)
    margins: list[tuple[str, int | None, int, float, float]] = []
    xs_scales = orbit.state_scales() * orbit.si_factors()
    for b in bounds:
        comp = getattr(b, "component", None)
        if b.name in free:
            i = free.index(b.name)
            s = model.si_factor(orbit.chains.quantity(b.name), p)
            v_lo[i], v_hi[i] = max(v_lo[i], b.lower / s), min(v_hi[i], b.upper / s)
        elif b.name in all_dec:
            continue  # the decision of a control that is not optimised: held constant
        elif b.name in flown or b.name in model.output_names:
            if b.name in model.output_names and model.output(b.name).size > 1 and comp is None:
                raise KeyError(f"bound on vector output '{b.name}' needs a component")
            scale = _margin_scale(orbit, b.name, comp, xs_scales)
            if np.isfinite(b.lower):
                margins.append((b.name, comp, +1, float(b.lower), scale))
            if np.isfinite(b.upper):
                margins.append((b.name, comp, -1, float(b.upper), scale))
        elif b.name in orbit.state_names:
            continue  # a chain state of a control that is not optimised
        else:
            raise KeyError(
                f"bound on unknown variable '{b.name}'; flown states: {flown}, decisions: {free}, "
                "outputs: see model.output_names"
            )
    if limits is not None:
        lo, hi = (np.asarray(a, float) for a in limits)
        if lo.shape != (len(all_dec),) or hi.shape != (len(all_dec),):
            raise ValueError(f"limits need one (lower, upper) per decision ({len(all_dec)})")
        v_lo = np.maximum(v_lo, lo[orbit.free_decisions])
        v_hi = np.minimum(v_hi, hi[orbit.free_decisions])
    if np.any(v_lo > v_hi):
        raise ValueError("the decision limits and the declared bounds leave no admissible value")
    return ConstraintSet(v_lo, v_hi, tuple(margins))


def _margin_scale(orbit: OptimalOrbit, name: str, comp: int | None, xs_scales: np.ndarray) -> float:
    """SI scale of a margin: the signal's largest magnitude along the orbit (so a
    margin of 1 is the whole excursion of the signal; a state takes the scale of its
    quantity), at least 1e-9."""
    if name in orbit.flown_names:
        return float(max(xs_scales[orbit.flown_names.index(name)], 1e-9))
    values = orbit_output(orbit, name, comp)
    return float(max(np.max(np.abs(values)), 1e-9))


def orbit_output(orbit: OptimalOrbit, name: str, comp: int | None = None, samples: int = 8) -> np.ndarray:
    """SI values of output ``name`` (component ``comp``) along the orbit, ``samples``
    points per interval."""
    m = orbit.model
    tau = (orbit.starts[:, None] + orbit.lengths[:, None] * np.linspace(0, 1, samples)[None, :]).ravel()
    f = _output_function(orbit, name)
    vals = np.array([np.asarray(f(t, orbit.x(t), orbit.v(t))).ravel() for t in tau])
    vals = vals[:, 0 if comp is None else comp]
    return vals * m.si_factor(m.output(name).quantity, orbit.p)


def _output_function(orbit: OptimalOrbit, name: str) -> ca.Function:
    """``Function(tau, x full, v full) -> output`` at the orbit's parameters."""
    m = orbit.model
    nx, nv = len(orbit.state_names), len(orbit.chains.decision_names)
    tau, x, v = ca.SX.sym("tau"), ca.SX.sym("x", nx), ca.SX.sym("v", nv)
    u = orbit.chains.controls(x[orbit.ny :], v)
    outs = m.output_function(tau, x[: orbit.ny], u, orbit.p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function("output", [tau, x, v], [outs[m.output_names.index(name)]])


@dataclass
class Linearisation:
    """The condensed linearisation of ``n`` samples (numeric).

    Attributes
    ----------
    A, B
        ``(n, nx, nx)`` and ``(n, nx, nv)``: ``dx_{k+1} / dx_k``, ``dx_{k+1} / dv_k``.
    end
        ``(n, nx)``: the sample ends ``X_d + m_d`` after one Newton step of the
        collocation equations at the current iterate.
    dK0, dKx, dKv
        The Newton step and the sensitivities of all collocation values,
        ``dK = dK0 + dKx dx + dKv dv``, shapes ``(n, nK)``, ``(n, nK, nx)``,
        ``(n, nK, nv)``.
    residual
        ``max |G|`` over the samples (the collocation equations at the iterate).
    """

    A: np.ndarray
    B: np.ndarray
    end: np.ndarray
    dK0: np.ndarray
    dKx: np.ndarray
    dKv: np.ndarray
    residual: float


@dataclass
class PredictionModel:
    """The discretised flown model of an orbit, and its constraint margins.

    Build it with :func:`prediction_model`.

    Attributes
    ----------
    orbit
        The orbit (its model and parameters are the controller's).
    scheme
        The Radau scheme of one sample.
    constraints
        The bounds enforced.
    nx, nv, nK
        Flown states, free decisions, collocation values per sample (``d nx``).
    compiled
        Whether the kernels are compiled C.
    """

    orbit: OptimalOrbit
    scheme: CollocationScheme
    constraints: ConstraintSet
    nx: int
    nv: int
    nK: int
    compiled: bool
    stage: ca.Function
    margin: ca.Function
    _maps: dict[tuple[str, int], ca.Function] = field(default_factory=dict)

    def _mapped(self, which: str, n: int) -> ca.Function:
        key = (which, n)
        if key not in self._maps:
            self._maps[key] = (self.stage if which == "stage" else self.margin).map(n)
        return self._maps[key]

    def initial_values(self, tau: np.ndarray, h: float, x: np.ndarray) -> np.ndarray:
        """Collocation values ``(n, nK)`` of samples starting at ``tau`` from ``x``
        ``(n, nx)``: the orbit's shape over each sample, shifted to start at ``x``."""
        idx = self.orbit.flown_indices
        out = np.empty((len(tau), self.nK))
        for k, t in enumerate(tau):
            ref0 = self.orbit.x(t)[idx]
            cols = [self.orbit.x(t + c * h)[idx] - ref0 + x[k] for c in self.scheme.points[1:]]
            out[k] = np.concatenate(cols)
        return out

    def linearise(
        self, tau: np.ndarray, h: float, X: np.ndarray, K: np.ndarray, V: np.ndarray
    ) -> Linearisation:
        """Linearise ``n`` samples at starts ``tau`` ``(n,)``, states ``X`` ``(n, nx)``,
        collocation values ``K`` ``(n, nK)`` and decisions ``V`` ``(n, nv)``."""
        n = len(tau)
        G, GK, Gx, Gv = self._mapped("stage", n)(tau, np.full(n, h), X.T, K.T, V.T)
        nK, nx, nv = self.nK, self.nx, self.nv
        G = np.asarray(G).T  # (n, nK)
        GK = np.asarray(GK).reshape(nK, n, nK).transpose(1, 0, 2)
        Gx = np.asarray(Gx).reshape(nK, n, nx).transpose(1, 0, 2)
        Gv = np.asarray(Gv).reshape(nK, n, nv).transpose(1, 0, 2)
        rhs = np.concatenate([G[:, :, None], Gx, Gv], axis=2)
        sol = -np.linalg.solve(GK, rhs)
        dK0, dKx, dKv = sol[:, :, 0], sol[:, :, 1 : 1 + nx], sol[:, :, 1 + nx :]
        last = slice(nK - nx, nK)
        return Linearisation(
            A=dKx[:, last, :],
            B=dKv[:, last, :],
            end=K[:, last] + dK0[:, last],
            dK0=dK0,
            dKx=dKx,
            dKv=dKv,
            residual=float(np.max(np.abs(G))) if G.size else 0.0,
        )

    def solve_samples(
        self,
        tau: np.ndarray,
        h: float,
        X: np.ndarray,
        V: np.ndarray,
        K: np.ndarray | None = None,
        iterations: int = 20,
        tol: float = 1e-11,
    ) -> tuple[np.ndarray, Linearisation]:
        """Newton-solve the collocation equations of ``n`` samples from ``X`` with
        ``V`` held; returns the collocation values and the linearisation there."""
        K = self.initial_values(tau, h, X) if K is None else K.copy()
        for _ in range(iterations):
            lin = self.linearise(tau, h, X, K, V)
            K = K + lin.dK0
            if float(np.max(np.abs(lin.dK0))) <= tol * max(1.0, float(np.max(np.abs(K)))):
                break
        return K, self.linearise(tau, h, X, K, V)

    def margins(
        self, tau: np.ndarray, X: np.ndarray, V: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scaled margins ``(n, nm)`` and their Jacobians ``(n, nm, nx)``,
        ``(n, nm, nv)`` at ``n`` points."""
        n, nm = len(tau), self.constraints.n_margins
        if nm == 0:
            return np.zeros((n, 0)), np.zeros((n, 0, self.nx)), np.zeros((n, 0, self.nv))
        g, gx, gv = self._mapped("margin", n)(tau, X.T, V.T)
        return (
            np.asarray(g).T,
            np.asarray(gx).reshape(nm, n, self.nx).transpose(1, 0, 2),
            np.asarray(gv).reshape(nm, n, self.nv).transpose(1, 0, 2),
        )


def flown_dynamics(orbit: OptimalOrbit) -> ca.Function:
    """``Function(tau, x, v) -> xdot`` on the flown state and the free decisions; the
    chain states and decisions of controls that were not optimised are held at the
    orbit's (constant) values."""
    F = orbit.explicit_dynamics()
    x_full, v_full = _embed(orbit)
    tau = ca.SX.sym("tau")
    x, v = ca.SX.sym("x", len(orbit.flown_indices)), ca.SX.sym("v", len(orbit.free_decisions))
    xdot = F(tau, x_full(x), v_full(v))[orbit.flown_indices]
    return ca.Function("flown_ode", [tau, x, v], [xdot], ["tau", "x", "v"], ["xdot"])


def _embed(orbit: OptimalOrbit):
    """Functions putting the flown state and free decisions into the full vectors."""
    x_const = np.asarray(orbit.nodes.X[0, :, 0], float)
    v_const = np.asarray(orbit.nodes.V[0], float)
    idx, dec = orbit.flown_indices, orbit.free_decisions

    def x_full(x: ca.SX) -> ca.SX:
        return ca.vertcat(*[x[idx.index(i)] if i in idx else ca.SX(x_const[i]) for i in range(len(x_const))])

    def v_full(v: ca.SX) -> ca.SX:
        return ca.vertcat(*[v[dec.index(i)] if i in dec else ca.SX(v_const[i]) for i in range(len(v_const))])

    return x_full, v_full


def _stage_kernel(orbit: OptimalOrbit, scheme: CollocationScheme) -> ca.Function:
    f = flown_dynamics(orbit)
    nx, nv, d = f.size1_in(1), f.size1_in(2), scheme.degree
    t0, h = ca.SX.sym("t0"), ca.SX.sym("h")
    x0, K, v = ca.SX.sym("x0", nx), ca.SX.sym("K", nx * d), ca.SX.sym("v", nv)
    Xs = [x0] + [K[j * nx : (j + 1) * nx] for j in range(d)]
    G = []
    for j in range(1, d + 1):
        slope = sum(scheme.C[r, j] * Xs[r] for r in range(d + 1))
        G.append(slope - h * f(t0 + h * scheme.points[j], Xs[j], v))
    G = ca.vertcat(*G)
    return ca.Function(
        "mpc_stage",
        [t0, h, x0, K, v],
        [G, ca.jacobian(G, K), ca.jacobian(G, x0), ca.jacobian(G, v)],
        ["t0", "h", "x0", "K", "v"],
        ["G", "G_K", "G_x", "G_v"],
    )


def _margin_kernel(orbit: OptimalOrbit, cons: ConstraintSet) -> ca.Function:
    m = orbit.model
    x_full, v_full = _embed(orbit)
    nx, nv = len(orbit.flown_indices), len(orbit.free_decisions)
    tau, x, v = ca.SX.sym("tau"), ca.SX.sym("x", nx), ca.SX.sym("v", nv)
    xf, vf = x_full(x), v_full(v)
    u = orbit.chains.controls(xf[orbit.ny :], vf)
    outs = m.output_function(tau, xf[: orbit.ny], u, orbit.p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    named = dict(zip(m.output_names, outs, strict=True))
    rows = []
    for name, comp, side, bound, scale in cons.margins:
        if name in orbit.flown_names:
            val = x[orbit.flown_names.index(name)] * m.si_factor(orbit.state_quantity(name), orbit.p)
        else:
            val = named[name] if comp is None else named[name][comp]
            val = val * m.si_factor(m.output(name).quantity, orbit.p)
        rows.append(side * (val - bound) / scale)
    g = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    return ca.Function(
        "mpc_margins",
        [tau, x, v],
        [g, ca.jacobian(g, x), ca.jacobian(g, v)],
        ["tau", "x", "v"],
        ["g", "g_x", "g_v"],
    )


def prediction_model(
    orbit: OptimalOrbit,
    constraints: ConstraintSet,
    degree: int = 2,
    *,
    compiled: bool = True,
) -> PredictionModel:
    """The discretised flown model of ``orbit`` with the margins of ``constraints``.

    Parameters
    ----------
    orbit
        The optimal orbit (its model and parameters).
    constraints
        From :func:`constraint_set`.
    degree
        Radau collocation points per sample (2: order 3; 3: order 5).
    compiled
        Compile the kernels to C (cached on disk, see :mod:`laksa_ocp.ocp.native`);
        without a C compiler they stay interpreted, with a warning.
    """
    if degree < 1:
        raise ValueError(f"degree must be >= 1, got {degree}")
    scheme = collocation_scheme(degree, "radau")
    stage = _stage_kernel(orbit, scheme)
    margin = _margin_kernel(orbit, constraints)
    if compiled:
        stage, margin = compile_function(stage), compile_function(margin)
    nx, nv = len(orbit.flown_indices), len(orbit.free_decisions)
    return PredictionModel(orbit, scheme, constraints, nx, nv, nx * degree, compiled, stage, margin)
