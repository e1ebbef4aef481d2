"""Objective terms by name, each a small function; users add their own with
:func:`register_term`.

A term has an *integrand* evaluated at every collocation point (a CasADi SX scalar in
SI units, or ``None``) and a *combine* step turning the horizon average of that
integrand and the horizon length (seconds) into the term's value in SI:

* ``mean_output``: horizon average of a model output (``output``, optional
  ``component``, optional ``projection`` vector for vector outputs) - mean winch
  power [W], mean rotor power [W], mean traction force [N]...
* ``mean_product``: horizon average of the product of two outputs (e.g. tension times
  reel speed).
* ``control_regularisation``: average of the sum of squares of the optimised highest
  control derivatives in SI, each divided by its ``scale`` (default 1).
* ``tracking``: average squared deviation of a state or output from a reference signal.
* ``horizon``: the horizon length [s].
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca

from ..control_laws import Signal


@dataclass
class PointContext:
    """What an integrand may use at one collocation point (dimensionless inputs)."""

    tau: ca.SX
    y: ca.SX
    u: ca.SX
    v: ca.SX
    outputs: Mapping[str, ca.SX]  # dimensionless model outputs
    si: Callable[[str], ca.SX | float]  # quantity name -> SI factor
    model: Any
    v_quantities: list[str]
    v_names: list[str]
    time_scale: float

    def output_si(self, name: str, component: int | None = None) -> ca.SX:
        var = self.model.output(name)
        val = self.outputs[name]
        if component is not None:
            val = val[component]
        return val * self.si(var.quantity)

    def state_si(self, name: str) -> ca.SX:
        i = self.model.state_index(name)
        return self.y[i] * self.si(self.model.states[i].quantity)


@dataclass(frozen=True)
class TermImpl:
    """A built term: integrand at a point and how to combine its average."""

    integrand: Callable[[PointContext], ca.SX] | None
    combine: Callable[[ca.MX, ca.MX], ca.MX]
    unit: str
    #: ``combine`` is ``average`` (or affine in the horizon alone): lets the NLP use the
    #: interval-wise exact Hessian; set False for any other combination
    affine: bool = True


TermFactory = Callable[[Mapping[str, Any], Any], TermImpl]
TERMS: dict[str, TermFactory] = {}


def register_term(name: str) -> Callable[[TermFactory], TermFactory]:
    """Decorator registering a term factory ``(options, model) -> TermImpl``."""

    def deco(fn: TermFactory) -> TermFactory:
        TERMS[name] = fn
        return fn

    return deco


def build_term(kind: str, options: Mapping[str, Any], model: Any) -> TermImpl:
    """The registered term ``kind`` for ``model``."""
    if kind not in TERMS:
        raise KeyError(f"unknown objective term '{kind}'; registered: {', '.join(sorted(TERMS))}")
    return TERMS[kind](options, model)


def _mean(avg: ca.MX, horizon: ca.MX) -> ca.MX:
    return avg


def _output_value(ctx: PointContext, opts: Mapping[str, Any]) -> ca.SX:
    name = opts["output"]
    if "projection" in opts:
        return ca.dot(ctx.output_si(name), ca.DM(opts["projection"]))
    return ctx.output_si(name, opts.get("component"))


@register_term("mean_output")
def _mean_output(opts: Mapping[str, Any], model: Any) -> TermImpl:
    var = model.output(opts["output"])  # raises KeyError with the list of names
    return TermImpl(lambda ctx: _output_value(ctx, opts), _mean, var.unit)


@register_term("mean_product")
def _mean_product(opts: Mapping[str, Any], model: Any) -> TermImpl:
    a, b = model.output(opts["first"]), model.output(opts["second"])

    def integrand(ctx: PointContext) -> ca.SX:
        return ctx.output_si(a.name, opts.get("first_component")) * ctx.output_si(
            b.name, opts.get("second_component")
        )

    return TermImpl(integrand, _mean, f"{a.unit}*{b.unit}")


@register_term("control_regularisation")
def _regularisation(opts: Mapping[str, Any], model: Any) -> TermImpl:
    scales = dict(opts.get("scales", {}))

    def integrand(ctx: PointContext) -> ca.SX:
        total = 0
        for i, name in enumerate(ctx.v_names):
            val = ctx.v[i] * ctx.si(ctx.v_quantities[i])
            total = total + (val / scales.get(name, 1.0)) ** 2
        return total

    return TermImpl(integrand, _mean, "-")


@register_term("tracking")
def _tracking(opts: Mapping[str, Any], model: Any) -> TermImpl:
    target: Signal = opts["reference"]
    name = opts["variable"]

    def integrand(ctx: PointContext) -> ca.SX:
        val = ctx.state_si(name) if name in model.state_names else ctx.output_si(name, opts.get("component"))
        return (val - target(ctx.tau * ctx.time_scale)) ** 2

    return TermImpl(integrand, _mean, "-")


@register_term("horizon")
def _horizon(opts: Mapping[str, Any], model: Any) -> TermImpl:
    return TermImpl(None, lambda avg, horizon: horizon, "s")
