"""LAKSA's PID law on the rate of a control (KiteSurf control type 3)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca

from ..model import Model
from .base import ControlLaw, LawContext, LawExpressions, fill_with_rates, rate_chain
from .signals import Signal


@dataclass(frozen=True)
class RatePID(ControlLaw):
    """PID law on the rate of a control (LAKSA KiteSurf control type 3).

    The control ``c`` becomes a law state; with the tracking error
    ``e = output[component] - target(t)`` (dimensionless, derivatives from the model's
    velocity and acceleration outputs),

        dc/dtau = g_i e + g_p de/dtau + g_d d2e/dtau2 .

    Gains are LAKSA's dimensionless ``g_*``; :meth:`from_si` converts SI gains
    ``k_i`` [rad/(m s)], ``k_p`` [rad/m], ``k_d`` [rad s/m].

    Parameters
    ----------
    control
        Name of the controlled input, e.g. ``"bar_angle"``.
    output, velocity_output, acceleration_output, component
        Model outputs giving the tracked coordinate and its first two derivatives.
    target
        Target of the tracked coordinate in metres, a function of time in seconds.
    g_i, g_p, g_d
        Dimensionless gains.
    derivative_in_rate
        LAKSA evaluates the dynamics with the PI part only of the rate (the D term
        needs the accelerations being computed) and adds the D term to the state
        derivative afterwards (``False``, default). ``True`` is not implemented.
    fixed
        Values of the other controls (SI); missing ones take the nominal values.
    state_name
        Name of the law state (LAKSA: ``"nu"``).
    initial
        Default initial value of the law state (SI).
    """

    control: str
    target: Signal
    g_i: float
    g_p: float
    g_d: float
    output: str = "position_G"
    velocity_output: str = "velocity_G"
    acceleration_output: str = "acceleration_G"
    component: int = 1
    fixed: Mapping[str, float] = field(default_factory=dict)
    state_name: str = "nu"
    initial: float = 0.0
    derivative_in_rate: bool = False

    def __post_init__(self) -> None:
        if self.derivative_in_rate:
            raise NotImplementedError("only LAKSA's PI-in-dynamics variant is implemented")

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return (self.state_name,)

    def initial_states(self) -> list[float]:
        return [self.initial]

    def state_quantities(self, model: Model) -> list[str]:
        return [model.controls[model.control_index(self.control)].quantity]

    def frozen_controls(self, model: Model) -> dict[str, float]:
        return {**model.nominal_controls, **self.fixed, self.control: self.initial}

    def build(self, ctx: LawContext) -> LawExpressions:
        model = ctx.model
        chain = rate_chain(model)
        rate_name = chain.get(self.control)
        if rate_name is None:
            raise ValueError(f"control '{self.control}' has no rate control in model '{model.name}'")
        consts = {
            k: ctx.to_dimensionless(ca.SX(float(v)), model.controls[model.control_index(k)].quantity)
            for k, v in self.fixed.items()
        }
        u_base = fill_with_rates(ctx, consts)
        # target in dimensionless length, derivatives in tau by AD
        y_star = self.target(ctx.time_si()) / ctx.length
        dy_star = ca.jacobian(y_star, ctx.tau)
        ddy_star = ca.jacobian(dy_star, ctx.tau)
        c = ctx.z[0]
        u0 = ca.vertcat(*[u_base[i] for i in range(model.n_controls)])
        u0[model.control_index(self.control)] = c
        u0[model.control_index(rate_name)] = 0
        outs0 = ctx.outputs(u0)
        k = self.component
        e = outs0[self.output][k] - y_star
        de = outs0[self.velocity_output][k] - dy_star
        rate_pi = self.g_i * e + self.g_p * de
        u = ca.SX(u0)
        u[model.control_index(rate_name)] = rate_pi
        outs = ctx.outputs(u)
        dde = outs[self.acceleration_output][k] - ddy_star
        zdot = rate_pi + self.g_d * dde
        return LawExpressions(u=u, zdot=ca.vertcat(zdot))

    @staticmethod
    def si_to_dimensionless_gains(
        k_i: float, k_p: float, k_d: float, length: float, time: float
    ) -> tuple[float, float, float]:
        """LAKSA's ``(g_i, g_p, g_d)`` from SI gains for reference scales (m, s)."""
        return k_i * length * time, k_p * length, k_d * length / time
