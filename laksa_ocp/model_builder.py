"""Assemble a :class:`~laksa_ocp.model.Model` from a system's symbolic equations.

Every model factory reads as the same sections::

    b = ModelBuilder("my_model", states=..., controls=..., parameters=..., citation=...)
    d = dimensionless_groups(b.p)                  # from the symbolic SI parameters
    ...kinematics, energies, forces of b.t, b.y, b.u...
    b.output("altitude", "length", "altitude of the vehicle", -r[2])
    ...                                            # each named output, any size
    return b.build(ode=ydot, implicit=(E, f), energy=(T, U),
                   scales=gravity_scales(L, g, m), ...)

The builder owns the symbols of the argument order ``(t, y, u, p)``, a stand-in
:attr:`ModelBuilder.ydot` for the state derivative (outputs that need accelerations are
written with it: the explicit output function substitutes the ODE's right-hand side, the
implicit one, used by collocation, takes the caller's derivative so no mass matrix is
solved there), and the list of named outputs. :meth:`ModelBuilder.build` makes the CasADi
functions and the immutable, checked :class:`Model`.

Conventions a model follows so that the analyses find what they need:

* an output ``altitude`` (length above the ground, scalar) lets simulations stop at
  ground contact and the generic plots show it;
* outputs whose names start with ``tension`` (scalars) are plotted as line tensions;
* the reference scales ``(length, time, force)`` make every quantity dimensionless
  (:func:`gravity_scales`: ``L``, ``sqrt(L/g)``, ``m g``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any, TypeVar

import casadi as ca

from .model import Model, Variable
from .parameters import ParameterSpec

ARGUMENTS = ("tau", "y", "u", "p")

O = TypeVar("O")


def build_options(cls: type[O], options: O | None, overrides: Mapping[str, Any]) -> O:
    """A factory's build options: ``options`` (default ``cls()``) with the keyword
    ``overrides`` applied (checked by ``cls``)."""
    if options is None:
        return cls(**overrides)
    return replace(options, **overrides) if overrides else options


def gravity_scales(length: ca.SX, gravity: ca.SX, mass: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The reference scales ``(L, sqrt(L/g), m g)`` of LAKSA's dimensionless variables."""
    return length, ca.sqrt(length / gravity), mass * gravity


class ModelBuilder:
    """Symbols, named outputs and the final assembly of one model.

    Parameters
    ----------
    name
        Registry name of the model (also the prefix of its CasADi functions).
    states, controls
        Named variables, in the order of ``y`` and ``u``.
    parameters
        Parameter schema, in the order of ``p``.
    citation
        The publication the model follows.

    Attributes
    ----------
    t, y, u
        Symbols of the dimensionless time, the state and the controls.
    p_vector
        Symbol of the parameter vector; :attr:`p` maps each dotted name to its entry.
    ydot
        Stand-in for ``dy/dtau`` in outputs that need the accelerations.
    """

    def __init__(
        self,
        name: str,
        *,
        states: Sequence[Variable],
        controls: Sequence[Variable],
        parameters: Sequence[ParameterSpec],
        citation: str = "",
    ):
        self.name = name
        self.states, self.controls = tuple(states), tuple(controls)
        self.parameters = tuple(parameters)
        self.citation = citation
        self.t = ca.SX.sym("tau")
        self.y = ca.SX.sym("y", len(self.states))
        self.u = ca.SX.sym("u", len(self.controls))
        self.p_vector = ca.SX.sym("p", len(self.parameters))
        self.p: dict[str, ca.SX] = {s.name: self.p_vector[i] for i, s in enumerate(self.parameters)}
        self.ydot = ca.SX.sym("ydot", len(self.states))
        self._outputs: list[tuple[Variable, ca.SX]] = []

    @property
    def arguments(self) -> list[ca.SX]:
        """``[t, y, u, p]``, the inputs of every model function."""
        return [self.t, self.y, self.u, self.p_vector]

    def output(self, name: str, quantity: str, description: str, expr: ca.SX) -> None:
        """Declare a named output (its size is that of ``expr``, dimensionless)."""
        self._outputs.append((Variable(name, quantity, description, int(expr.numel())), expr))

    def outputs(self, entries: Sequence[tuple]) -> None:
        """Declare several outputs, each ``(name, quantity, description, expr)`` or a
        ``(Variable, expr)`` pair (e.g. from :mod:`laksa_ocp.mechanics.drawing`)."""
        for entry in entries:
            if isinstance(entry[0], Variable):
                var, expr = entry
                self.output(var.name, var.quantity, var.description, expr)
            else:
                self.output(*entry)

    def _function(self, kind: str, outs: Sequence[ca.SX], names: Sequence[str], extra=()) -> ca.Function:
        ins, in_names = self.arguments + [e for e, _ in extra], list(ARGUMENTS) + [n for _, n in extra]
        return ca.Function(f"{self.name}_{kind}", ins, list(outs), in_names, list(names))

    def build(
        self,
        *,
        ode: ca.SX,
        implicit: tuple[ca.SX, ca.SX],
        scales: tuple[ca.SX, ca.SX, ca.SX],
        energy: tuple[ca.SX, ca.SX] | None = None,
        substitute: tuple[Sequence[ca.SX], Sequence[ca.SX]] | None = None,
        n_coordinates: int = 0,
        nominal_controls: Mapping[str, float] | None = None,
        trim_guess: Sequence[float] = (),
        trim_presolve: tuple[tuple[str, ...], tuple[str, ...]] | None = None,
        options: Mapping[str, Any] | None = None,
    ) -> Model:
        """The model of these equations.

        Parameters
        ----------
        ode
            ``dy/dtau`` as an expression of ``(t, y, u, p)``.
        implicit
            ``(E, f)`` with ``E dy/dtau = f`` (no inverse of ``E`` in ``f``).
        scales
            ``(length, time, force)`` in SI as expressions of ``p`` alone.
        energy
            ``(kinetic, potential)`` energies, or ``None``.
        substitute
            ``(symbols, expressions)``: stand-in symbols the equations were written with,
            replaced in every expression before the functions are made.
        n_coordinates, nominal_controls, trim_guess, trim_presolve, options
            The :class:`Model` fields of the same names.
        """
        E, f = implicit
        kinetic, potential = energy if energy is not None else (ca.SX(0), ca.SX(0))
        exprs = [ode, E, f, kinetic, potential] + [e for _, e in self._outputs]
        if substitute is not None:
            exprs = ca.substitute(exprs, list(substitute[0]), list(substitute[1]))
        ode, E, f, kinetic, potential = exprs[:5]
        outs = exprs[5:]
        names = [v.name for v, _ in self._outputs]
        needs_ydot = any(ca.depends_on(e, self.ydot) for e in outs)
        if needs_ydot:
            implicit_outputs = self._function("outputs_implicit", outs, names, [(self.ydot, "ydot")])
            output_function = self._function("outputs", implicit_outputs(*self.arguments, ode), names)
        else:
            implicit_outputs = None
            output_function = self._function("outputs", outs, names)
        return Model(
            name=self.name,
            states=self.states,
            controls=self.controls,
            parameters=self.parameters,
            outputs=tuple(v for v, _ in self._outputs),
            ode=self._function("ode", [ode], ["ydot"]),
            implicit=self._function("implicit", [E, f], ["E", "f"]),
            output_function=output_function,
            scales=ca.Function(
                f"{self.name}_scales", [self.p_vector], list(scales), ["p"], ["length", "time", "force"]
            ),
            energy=None
            if energy is None
            else self._function("energy", [kinetic, potential], ["kinetic", "potential"]),
            output_function_implicit=implicit_outputs,
            n_coordinates=n_coordinates,
            nominal_controls=dict(nominal_controls or {}),
            trim_guess=tuple(float(v) for v in trim_guess),
            trim_presolve=trim_presolve,
            options=dict(options or {}),
            citation=self.citation,
        )
