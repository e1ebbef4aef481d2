"""Objective terms by name, each a small function, registered in
:mod:`laksa_ocp.registry`; users add their own with :func:`register_term`.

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

from ..inputs.schema import block_from_mapping
from ..laws.signals import Signal
from ..model import Model
from ..options import option


@dataclass
class PointContext:
    """What an integrand may use at one collocation point (dimensionless inputs)."""

    tau: ca.SX
    y: ca.SX
    u: ca.SX
    v: ca.SX
    outputs: Mapping[str, ca.SX]  # dimensionless model outputs
    si: Callable[[str], ca.SX | float]  # quantity name -> SI factor
    model: Model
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


TermFactory = Callable[[Any, "Model"], TermImpl]


@dataclass(frozen=True)
class TermKind:
    """A registered term: its factory ``(options, model) -> TermImpl`` and the dataclass
    of its options (``None``: the factory takes the options mapping as given)."""

    factory: TermFactory
    options: type | None = None


#: terms by name (the built-in ones are registered in :mod:`laksa_ocp.registry`)
TERMS: dict[str, TermKind] = {}


def register_term(name: str, factory: TermFactory | None = None, options: type | None = None):
    """Register a term factory ``(options, model) -> TermImpl`` as ``name``, with the
    dataclass of its options (read and checked like every option block; ``None``: the
    factory gets the mapping as given). Without ``factory``, a decorator that does so."""
    if factory is not None:
        TERMS[name] = TermKind(factory, options)
        return factory

    def deco(fn: TermFactory) -> TermFactory:
        TERMS[name] = TermKind(fn, options)
        return fn

    return deco


def term_options(kind: str, options: Mapping[str, Any], *, where: str = "", file: str | None = None) -> Any:
    """The options of term ``kind`` checked against its schema (unknown keys, types and
    ranges; errors name ``where``), or the mapping itself for a term without one."""
    if kind not in TERMS:
        raise KeyError(f"unknown objective term '{kind}'; registered: {', '.join(sorted(TERMS))}")
    cls = TERMS[kind].options
    return dict(options) if cls is None else block_from_mapping(cls, options, where=where, file=file)


def build_term(kind: str, options: Mapping[str, Any], model: Model) -> TermImpl:
    """The registered term ``kind`` for ``model``."""
    return TERMS[kind].factory(term_options(kind, options, where=f"objective term '{kind}'"), model)


def _mean(avg: ca.MX, horizon: ca.MX) -> ca.MX:
    return avg


@dataclass(frozen=True)
class MeanOutputOptions:
    """Options of ``mean_output``.

    Attributes
    ----------
    output
        The model output averaged over the horizon.
    component
        Component of a vector output (0-based).
    projection
        Vector a vector output is projected on (instead of a component).
    """

    output: str
    component: int | None = option(None, minimum=0)
    projection: tuple[float, ...] | None = None


def _output_value(ctx: PointContext, opts: MeanOutputOptions) -> ca.SX:
    if opts.projection is not None:
        return ca.dot(ctx.output_si(opts.output), ca.DM(list(opts.projection)))
    return ctx.output_si(opts.output, opts.component)


def mean_output(opts: MeanOutputOptions, model: Model) -> TermImpl:
    """Horizon average of a model output."""
    var = model.output(opts.output)  # raises KeyError with the list of names
    return TermImpl(lambda ctx: _output_value(ctx, opts), _mean, var.unit)


@dataclass(frozen=True)
class MeanProductOptions:
    """Options of ``mean_product``.

    Attributes
    ----------
    first, second
        The two model outputs multiplied.
    first_component, second_component
        Components of vector outputs (0-based).
    """

    first: str
    second: str
    first_component: int | None = option(None, minimum=0)
    second_component: int | None = option(None, minimum=0)


def mean_product(opts: MeanProductOptions, model: Model) -> TermImpl:
    """Horizon average of the product of two outputs."""
    a, b = model.output(opts.first), model.output(opts.second)

    def integrand(ctx: PointContext) -> ca.SX:
        return ctx.output_si(a.name, opts.first_component) * ctx.output_si(b.name, opts.second_component)

    return TermImpl(integrand, _mean, f"{a.unit}*{b.unit}")


@dataclass(frozen=True)
class RegularisationOptions:
    """Options of ``control_regularisation``.

    Attributes
    ----------
    scales
        SI scale of each optimised decision by name (default 1).
    """

    scales: Mapping[str, float] = option(default_factory=dict)


def control_regularisation(opts: RegularisationOptions, model: Model) -> TermImpl:
    """Average of the sum of squares of the decisions in SI, each over its scale."""
    scales = dict(opts.scales)

    def integrand(ctx: PointContext) -> ca.SX:
        total = 0
        for i, name in enumerate(ctx.v_names):
            val = ctx.v[i] * ctx.si(ctx.v_quantities[i])
            total = total + (val / scales.get(name, 1.0)) ** 2
        return total

    return TermImpl(integrand, _mean, "-")


@dataclass(frozen=True)
class TrackingOptions:
    """Options of ``tracking`` (from code: the reference is a signal).

    Attributes
    ----------
    variable
        The state or output tracked.
    reference
        Its reference, a :class:`~laksa_ocp.laws.signals.Signal` of time (SI).
    component
        Component of a vector output (0-based).
    """

    variable: str
    reference: Signal
    component: int | None = option(None, minimum=0)


def tracking(opts: TrackingOptions, model: Model) -> TermImpl:
    """Average squared deviation of a state or output from a reference signal."""
    name, target = opts.variable, opts.reference

    def integrand(ctx: PointContext) -> ca.SX:
        val = ctx.state_si(name) if name in model.state_names else ctx.output_si(name, opts.component)
        return (val - target(ctx.tau * ctx.time_scale)) ** 2

    return TermImpl(integrand, _mean, "-")


@dataclass(frozen=True)
class NoOptions:
    """A term without options."""


def horizon(opts: NoOptions, model: Model) -> TermImpl:
    """The horizon length [s]."""
    return TermImpl(None, lambda avg, horizon: horizon, "s")
