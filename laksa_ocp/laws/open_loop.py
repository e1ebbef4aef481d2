"""Open-loop laws: constant controls and controls following signals of time.

* :class:`ConstantControls` - fixed controls (LAKSA control type 0).
* :class:`OpenLoop` - each control a :class:`~laksa_ocp.laws.signals.Signal` of time:
  :class:`~laksa_ocp.laws.signals.TanhRamp` (LAKSA's pull-up),
  :class:`~laksa_ocp.laws.signals.Sinusoid` (LAKSA's sinusoidal steering).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model import Model
from .base import ControlLaw, LawContext, LawExpressions, fill_with_rates
from .signals import Constant, Signal, Sinusoid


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
        return LawExpressions(u=fill_with_rates(ctx, vals), zdot=ca.SX(0, 1))

    def frozen_controls(self, model: Model) -> dict[str, float]:
        return {**model.nominal_controls, **self.values}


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
        return LawExpressions(u=fill_with_rates(ctx, vals), zdot=ca.SX(0, 1))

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
        # controls at t = 0 (SI): each signal evaluated numerically, kept with the law
        # for the signals it holds (a CasADi evaluation costs more than a trim step)
        key = tuple((k, id(s)) for k, s in self.signals.items())
        kept = self.__dict__.get("_signals_at_zero")
        if kept is None or kept[0] != key:
            values = {k: float(ca.evalf(s(ca.SX(0.0)))) for k, s in self.signals.items()}
            # the signals kept alive with their values, so their ids stay theirs
            kept = (key, values, tuple(self.signals.values()))
            self.__dict__["_signals_at_zero"] = kept
        return {**model.nominal_controls, **kept[1]}
