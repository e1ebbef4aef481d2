"""Fly an optimal-control solution: the optimal law as a :class:`ControlLaw`.

:class:`OptimalControlLaw` replays the optimal decisions periodically. Its states are
the control-chain states ``z`` of the optimised controls (``u``, ``u'``, ... up to one
below the decision), initialised from the solution and driven by the piecewise-constant
decisions ``v*(tau mod T)``, so the model sees exactly the ``u``, ``u'``, ``u''`` the
collocation used. Chains of controls that were not optimised are constants.

With gains (a :class:`~laksa_ocp.ocp.tvlqr.PeriodicGains`), the decisions get the
time-varying state feedback

    v = v*(tau) - K(tau) (x - x*(tau)),     x = [y; z_free],

with ``x*(tau)`` the collocation polynomials: the closed loop tracks the optimal orbit.
With ``limits`` (e.g. :func:`decision_limits` of the problem's declared bounds) the
applied decisions, feedback included, are clipped to them: actuator rate limits.
The law is periodic (:meth:`period`) and its decisions jump at the interval boundaries
(:meth:`breakpoints`), where integrators restart.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..laws.base import ControlLaw, LawContext, LawExpressions
from ..model import Model
from .protocols import SavedProblem
from .reference import OptimalOrbit
from .solve import OcpSolution, SavedSolution
from .spec import Bound
from .tvlqr import PeriodicGains


@dataclass(frozen=True, eq=False)
class OptimalControlLaw(ControlLaw):
    """Periodic replay of an optimal solution, open loop or with TV-LQR feedback.

    Parameters
    ----------
    orbit
        The optimal orbit (:meth:`OptimalOrbit.from_solution` or
        :meth:`OptimalOrbit.from_saved`).
    gains
        Periodic feedback gains (:func:`~laksa_ocp.ocp.tvlqr.periodic_lqr`); ``None``
        flies the decisions open loop.
    limits
        ``(lower, upper)`` of every decision (dimensionless, ``+-inf`` where none): the
        decisions applied are clipped to them (saturation); ``None`` applies them as
        computed.

    Notes
    -----
    The law's arithmetic uses only the orbit's numbers (``x*``, ``v*``, ``K``): flown on
    a plant with other parameters or another wind model, the controller keeps the
    nominal model. The plant must have the same controls as the orbit's model.
    """

    orbit: OptimalOrbit
    gains: PeriodicGains | None = None
    limits: tuple[np.ndarray, np.ndarray] | None = None

    @classmethod
    def from_solution(cls, solution: OcpSolution, gains: PeriodicGains | None = None) -> OptimalControlLaw:
        """The law of an :class:`~laksa_ocp.ocp.solve.OcpSolution`."""
        return cls(OptimalOrbit.from_solution(solution), gains)

    @classmethod
    def from_saved(
        cls, saved: SavedSolution, problem: SavedProblem, gains: PeriodicGains | None = None
    ) -> OptimalControlLaw:
        """The law of a :class:`~laksa_ocp.ocp.solve.SavedSolution` of ``problem``."""
        return cls(OptimalOrbit.from_saved(saved, problem), gains)

    def with_gains(self, gains: PeriodicGains | None) -> OptimalControlLaw:
        """The same law with feedback ``gains`` (``None``: open loop)."""
        return OptimalControlLaw(self.orbit, gains, self.limits)

    def with_limits(self, limits: tuple[np.ndarray, np.ndarray] | None) -> OptimalControlLaw:
        """The same law with the decisions clipped to ``limits`` (``None``: unclipped)."""
        return OptimalControlLaw(self.orbit, self.gains, limits)

    @property
    def feedback(self) -> bool:
        """Whether the law feeds the tracking error back."""
        return self.gains is not None

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        names = self.orbit.chains.state_names
        return tuple(names[i] for i in self.orbit.free_chain_states)

    def initial_states(self) -> list[float]:
        """The chain states of the solution at ``tau = 0``."""
        z0 = self.orbit.nodes.X[0, self.orbit.ny :, 0]
        return [float(z0[i]) for i in self.orbit.free_chain_states]

    def state_quantities(self, model: Model) -> list[str]:
        return [self.orbit.chains.quantity(n) for n in self.state_names]

    def frozen_controls(self, model: Model) -> dict[str, float]:
        """Controls of the solution at ``tau = 0`` (SI)."""
        o = self.orbit
        z0 = ca.DM(o.nodes.X[0, o.ny :, 0])
        u0 = np.asarray(ca.evalf(o.chains.controls(ca.SX(z0), ca.SX(ca.DM(o.nodes.V[0]))))).ravel()
        return {
            c.name: float(u0[i]) * model.si_factor(c.quantity, o.p) for i, c in enumerate(o.model.controls)
        }

    def period(self, model: Model, p: np.ndarray) -> float | None:
        """The solution's horizon ``T`` (tau)."""
        return self.orbit.period

    def breakpoints(self, model: Model, p: np.ndarray, tau0: float, tau1: float) -> list[float]:
        """Interval boundaries of the solution (the decisions jump there)."""
        return self.orbit.v.boundaries(tau0, tau1)

    def reference_decisions(self, ctx: LawContext, reference: tuple | None = None) -> ca.SX:
        """The decisions ``v`` the law applies (symbolic), feedback included.

        ``reference`` is ``(v*, x*, K)`` as expressions; default the orbit's piecewise
        polynomials of ``ctx.tau`` (see :meth:`segment_form` for the per-segment form).
        """
        o = self.orbit
        if reference is None:
            K = self.gains.matrix_symbolic(ctx.tau) if self.gains is not None else None
            reference = (o.v.symbolic(ctx.tau), o.x.symbolic(ctx.tau)[o.flown_indices], K)
        v_ref, x_ref, K = reference
        v = ca.SX(v_ref)
        if self.gains is not None:
            x = ca.vertcat(ctx.y, ctx.z)
            dv = -ca.mtimes(K, x - x_ref)
            for j, i in enumerate(o.free_decisions):
                v[i] = v[i] + dv[j]
        if self.limits is not None:
            lo, hi = (np.asarray(a, float) for a in self.limits)
            if lo.shape != (v.numel(),) or hi.shape != (v.numel(),):
                raise ValueError(f"limits need one (lower, upper) per decision ({v.numel()})")
            for i in range(v.numel()):
                if np.isfinite(lo[i]):
                    v[i] = ca.fmax(v[i], lo[i])
                if np.isfinite(hi[i]):
                    v[i] = ca.fmin(v[i], hi[i])
        return v

    def build(self, ctx: LawContext) -> LawExpressions:
        return self._expressions(ctx, None)

    def _expressions(self, ctx: LawContext, reference: tuple | None) -> LawExpressions:
        o = self.orbit
        if ctx.model.control_names != o.model.control_names:
            raise ValueError(
                f"plant controls {ctx.model.control_names} differ from the solution's {o.model.control_names}"
            )
        nz = len(o.chains.state_names)
        z_const = o.nodes.X[0, o.ny :, 0]
        free = {i: j for j, i in enumerate(o.free_chain_states)}
        levels = [ctx.z[free[i]] if i in free else ca.SX(float(z_const[i])) for i in range(nz)]
        z = ca.vertcat(*levels) if levels else ca.SX(0, 1)
        v = self.reference_decisions(ctx, reference)
        u = o.chains.controls(z, v)
        zdot_all = o.chains.derivatives(z, v)
        zdot = ca.vertcat(*[zdot_all[i] for i in o.free_chain_states]) if free else ca.SX(0, 1)
        return LawExpressions(u=u, zdot=zdot)

    def segment_form(self) -> SegmentForm:
        """The law on one interval of the orbit at a time, with that interval's
        polynomials as numeric parameters (see :class:`SegmentForm`)."""
        return SegmentForm(self)


@dataclass(frozen=True, eq=False)
class SegmentForm:
    """An :class:`OptimalControlLaw` restricted to one interval of its orbit.

    Between two breakpoints the law's references ``v*``, ``x*`` and ``K`` are single
    polynomials; passing their coefficients as parameters ``q`` of the right-hand side
    (instead of selecting the interval symbolically among all ``N``, which costs a
    product with the whole coefficient table at every evaluation) makes the closed
    loop's right-hand side as small as the model's plus a few products: an integrator
    restarted at every breakpoint passes :meth:`parameters` of each segment.

    ``q = [t_k + n T, h_k, vec(x* coefficients), v*_k, vec(K coefficients)]``.
    """

    law: OptimalControlLaw

    @property
    def _sizes(self) -> tuple[int, int, int, int]:
        o = self.law.orbit
        q1 = o.x.coefficients.shape[2]
        qk = self.law.gains.K.coefficients.shape[2] if self.law.gains is not None else 0
        nk = self.law.gains.K.coefficients.shape[1] if self.law.gains is not None else 0
        return len(o.flown_indices), q1, nk, qk

    @property
    def size(self) -> int:
        """Number of parameters of a segment."""
        nf, q1, nk, qk = self._sizes
        return 2 + nf * q1 + len(self.law.orbit.chains.decision_names) + nk * qk

    def intervals(self, taus: np.ndarray) -> np.ndarray:
        """``(n, k)`` of each time: period ``n`` and interval ``k`` of ``tau`` (at a
        boundary, the interval that starts there, as the law itself selects)."""
        o = self.law.orbit
        taus = np.asarray(taus, float)
        n = np.floor(taus / o.period)
        tm = taus - o.period * n
        k = np.clip(np.searchsorted(o.starts, tm, side="right") - 1, 0, len(o.starts) - 1)
        return np.stack([n, k], axis=-1).astype(int)

    def parameters(self, tau_a: float, tau_b: float) -> np.ndarray:
        """``q`` of the segment ``[tau_a, tau_b]`` (inside one interval of the orbit)."""
        n, k = self.intervals(np.array([0.5 * (tau_a + tau_b)]))[0]
        return self.interval_parameters(int(n), int(k))

    def interval_parameters(self, n: int, k: int) -> np.ndarray:
        """``q`` of interval ``k`` in period ``n``."""
        o = self.law.orbit
        xc = np.array(o.x.coefficients[k][o.flown_indices], float)
        if o.x.offsets is not None:
            xc[:, 0] += n * np.asarray(o.x.offsets, float)[o.flown_indices]
        parts = [[n * o.period + o.starts[k], o.lengths[k]], xc.T.ravel(), o.nodes.V[k]]
        if self.law.gains is not None:
            parts.append(np.asarray(self.law.gains.K.coefficients[k], float).T.ravel())
        return np.concatenate([np.asarray(a, float).ravel() for a in parts])

    def expressions(self, ctx: LawContext, q: ca.SX) -> LawExpressions:
        """The law's controls and state derivatives with the segment's parameters ``q``."""
        nf, q1, nk, qk = self._sizes
        nv = len(self.law.orbit.chains.decision_names)
        s = (ctx.tau - q[0]) / q[1]
        at = 2

        def horner(rows: int, cols: int) -> ca.SX:
            nonlocal at
            C = ca.reshape(q[at : at + rows * cols], rows, cols)
            at += rows * cols
            value = C[:, cols - 1]
            for j in range(cols - 2, -1, -1):
                value = value * s + C[:, j]
            return value

        x_ref = horner(nf, q1)
        v_ref = q[at : at + nv]
        at += nv
        K = None
        if self.law.gains is not None:
            nv_free, nx = self.law.gains.shape
            K = ca.reshape(horner(nk, qk), nx, nv_free).T
        return self.law._expressions(ctx, (v_ref, x_ref, K))


def decision_limits(orbit: OptimalOrbit, bounds: Sequence[Bound]) -> tuple[np.ndarray, np.ndarray]:
    """Dimensionless ``(lower, upper)`` of the orbit's decisions from declared bounds.

    Parameters
    ----------
    orbit
        The optimal orbit whose decisions are bounded.
    bounds
        :class:`~laksa_ocp.ocp.spec.Bound` objects in SI (e.g. ``problem.ocp.spec.bounds``);
        those that name a decision (the highest derivative of a control chain, such as
        ``reel_out_acceleration`` or ``aileron_rate``) are used, the others ignored.

    Returns
    -------
    tuple of numpy.ndarray
        Lower and upper limit per decision, ``-inf``/``+inf`` where none is declared.
    """
    names = list(orbit.chains.decision_names)
    lo, hi = np.full(len(names), -np.inf), np.full(len(names), np.inf)
    for b in bounds:
        if b.name in names:
            i = names.index(b.name)
            scale = orbit.model.si_factor(orbit.chains.quantity(b.name), orbit.p)
            lo[i], hi[i] = b.lower / scale, b.upper / scale
    return lo, hi
