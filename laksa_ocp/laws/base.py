"""What every control law is: symbolic controls from ``(tau, y, z, p)``.

A law produces the model's control vector ``u`` (values *and* the rates the dynamics
need, kept consistent by differentiating the signals with AD) as a symbolic function of
``(tau, y, z, p)``, where ``z`` are the law's own states (integrators) with derivatives
``zdot``. Laws are written in SI (seconds, metres, radians) and converted with the
model's symbolic reference scales, so they stay valid when parameters change.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model import Model
from ..quantities import quantity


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

    def equilibrium_procedure(self) -> Callable | None:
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


def rate_chain(model: Model) -> dict[str, str]:
    """Map control name -> name of the control that is its time derivative."""
    return {c.derivative_of: c.name for c in model.controls if c.derivative_of}


def fill_with_rates(ctx: LawContext, values: Mapping[str, ca.SX]) -> ca.SX:
    """Control vector from dimensionless value expressions of tau, with rates by AD."""
    model = ctx.model
    chain = rate_chain(model)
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
