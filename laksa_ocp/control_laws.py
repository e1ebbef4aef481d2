"""Control laws: open-loop signals and state feedback, closed around any model.

A law produces the model's control vector ``u`` (values *and* the rates the dynamics
need, kept consistent by differentiating the signals with AD) as a symbolic function of
``(tau, y, z, p)``, where ``z`` are the law's own states (integrators) with derivatives
``zdot``. Laws are written in SI (seconds, metres, radians) and converted with the
model's symbolic reference scales, so they stay valid when parameters change.

Laws available:

* :class:`ConstantControls` - fixed controls (LAKSA control type 0).
* :class:`OpenLoop` - each control a :class:`Signal` of time: :class:`Constant`,
  :class:`TanhRamp` (LAKSA's pull-up), :class:`Sinusoid` (LAKSA's sinusoidal steering).
* :class:`RatePID` - PID on the rate of one control tracking a target for one output
  component (LAKSA KiteSurf control type 3).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .model import Model
from .quantities import quantity


@dataclass
class LawContext:
    """Symbols a law is built from."""

    model: Model
    tau: ca.SX
    y: ca.SX
    z: ca.SX
    p: ca.SX

    def __post_init__(self) -> None:
        L, T, F = self.model.scales(self.p)
        self.length, self.time, self.force = L, T, F

    def time_si(self) -> ca.SX:
        """Physical time in seconds."""
        return self.tau * self.time

    def to_dimensionless(self, value: ca.SX, quantity_name: str) -> ca.SX:
        """Divide an SI value by the scale of its quantity."""
        return value / quantity(quantity_name).scale(self.length, self.time, self.force)

    def outputs(self, u: ca.SX) -> dict[str, ca.SX]:
        """Model outputs (dimensionless) at ``(tau, y, u, p)``."""
        vals = self.model.output_function(self.tau, self.y, u, self.p)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        return dict(zip(self.model.output_names, vals, strict=True))


@dataclass(frozen=True)
class LawExpressions:
    """What a law contributes: controls ``u`` and its states' derivatives ``zdot``."""

    u: ca.SX
    zdot: ca.SX


class ControlLaw(ABC):
    """Base class of control laws."""

    #: names of the law's own states (appended after the model's states)
    state_names: tuple[str, ...] = ()

    @abstractmethod
    def build(self, ctx: LawContext) -> LawExpressions:
        """Symbolic controls and law-state derivatives."""

    def initial_states(self) -> list[float]:
        """Default initial values of the law's states."""
        return [0.0] * len(self.state_names)

    def state_quantities(self, model: Model) -> list[str]:
        """Physical quantity of each law state (for SI conversion)."""
        return ["dimensionless"] * len(self.state_names)

    def frozen_controls(self, model: Model) -> dict[str, float]:
        """Constant control values for an equilibrium of this law (SI)."""
        return dict(model.nominal_controls)

    def equilibrium_procedure(self):
        """A model-specific equilibrium procedure ``(problem, tau0) -> Equilibrium``
        for this law, or ``None`` for the generic trim (the default)."""
        return None

    def period(self, model: Model, p: np.ndarray) -> float | None:
        """Period of the law in time (dimensionless ``tau``), or ``None`` if not periodic."""
        return None

    def breakpoints(self, model: Model, p: np.ndarray, tau0: float, tau1: float) -> list[float]:
        """Times in ``(tau0, tau1)`` (dimensionless) where the controls or their rates are
        not smooth in time; integrators restart there (default: none)."""
        return []


def _rate_chain(model: Model) -> dict[str, str]:
    """Map control name -> name of the control that is its time derivative."""
    return {c.derivative_of: c.name for c in model.controls if c.derivative_of}


def _fill_with_rates(ctx: LawContext, values: Mapping[str, ca.SX]) -> ca.SX:
    """Control vector from dimensionless value expressions of tau, with rates by AD."""
    model = ctx.model
    chain = _rate_chain(model)
    u = [ca.SX(0)] * model.n_controls
    nominal = model.nominal_controls
    for c in model.controls:
        if c.derivative_of is None:
            u[model.control_index(c.name)] = ca.SX(ctx.to_dimensionless(nominal.get(c.name, 0.0), c.quantity))
    for name, expr in values.items():
        k = model.control_index(name)
        u[k] = expr
        rate_name = chain.get(name)
        while rate_name is not None:
            expr = ca.jacobian(expr, ctx.tau)
            u[model.control_index(rate_name)] = expr
            rate_name = chain.get(rate_name)
    return ca.vertcat(*u)


@dataclass(frozen=True)
class ConstantControls(ControlLaw):
    """Constant controls in SI (missing ones take the model's nominal values, rates 0)."""

    values: Mapping[str, float] = field(default_factory=dict)

    def build(self, ctx: LawContext) -> LawExpressions:
        model = ctx.model
        vals = {
            k: ctx.to_dimensionless(ca.SX(float(v)), model.controls[model.control_index(k)].quantity)
            for k, v in self.values.items()
        }
        return LawExpressions(u=_fill_with_rates(ctx, vals), zdot=ca.SX(0, 1))

    def frozen_controls(self, model: Model) -> dict[str, float]:
        return {**model.nominal_controls, **self.values}


class Signal(ABC):
    """A scalar function of physical time (SI in, SI out)."""

    @abstractmethod
    def __call__(self, t: ca.SX) -> ca.SX: ...


@dataclass(frozen=True)
class Constant(Signal):
    """``value``."""

    value: float

    def __call__(self, t: ca.SX) -> ca.SX:
        return ca.SX(self.value) + 0 * t


@dataclass(frozen=True)
class TanhRamp(Signal):
    """``initial + (final - initial) (1 + tanh((t - start)/rise)) / 2`` (LAKSA pull-up)."""

    initial: float
    final: float
    start: float
    rise: float

    def __call__(self, t: ca.SX) -> ca.SX:
        return self.initial + (self.final - self.initial) * (1 + ca.tanh((t - self.start) / self.rise)) / 2


@dataclass(frozen=True)
class Sinusoid(Signal):
    """``offset + amplitude sin(omega t + phase)``."""

    amplitude: float
    omega: float
    offset: float = 0.0
    phase: float = 0.0

    def __call__(self, t: ca.SX) -> ca.SX:
        return self.offset + self.amplitude * ca.sin(self.omega * t + self.phase)


@dataclass(frozen=True)
class OpenLoop(ControlLaw):
    """Each named control follows a :class:`Signal` of time; its rates follow by AD."""

    signals: Mapping[str, Signal] = field(default_factory=dict)

    def build(self, ctx: LawContext) -> LawExpressions:
        model = ctx.model
        t = ctx.time_si()
        vals = {
            k: ctx.to_dimensionless(s(t), model.controls[model.control_index(k)].quantity)
            for k, s in self.signals.items()
        }
        return LawExpressions(u=_fill_with_rates(ctx, vals), zdot=ca.SX(0, 1))

    def period(self, model: Model, p: np.ndarray) -> float | None:
        """``2 pi / omega`` (in tau) when every non-constant signal is a :class:`Sinusoid`
        of the same ``omega``; otherwise ``None``."""
        omegas = set()
        for s in self.signals.values():
            if isinstance(s, Sinusoid) and s.amplitude != 0 and s.omega != 0:
                omegas.add(abs(s.omega))
            elif not isinstance(s, (Constant, Sinusoid)):
                return None
        if len(omegas) != 1:
            return None
        return 2 * np.pi / omegas.pop() / model.reference_scales(p)[1]

    def frozen_controls(self, model: Model) -> dict[str, float]:
        # controls at t = 0 (SI): evaluate each signal numerically
        out = dict(model.nominal_controls)
        for k, s in self.signals.items():
            out[k] = float(ca.evalf(s(ca.SX(0.0))))
        return out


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
        chain = _rate_chain(model)
        rate_name = chain.get(self.control)
        if rate_name is None:
            raise ValueError(f"control '{self.control}' has no rate control in model '{model.name}'")
        consts = {
            k: ctx.to_dimensionless(ca.SX(float(v)), model.controls[model.control_index(k)].quantity)
            for k, v in self.fixed.items()
        }
        u_base = _fill_with_rates(ctx, consts)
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
