"""The model contract shared by every system.

A :class:`Model` is an immutable bundle of named variables and CasADi functions, all with
the argument order ``(t, y, u, p)``:

* ``t`` dimensionless time ``tau``;
* ``y`` the state in LAKSA's order and dimensionless scaling;
* ``u`` the controls (with the rates the dynamics need, e.g. ``power_ratio_rate``);
* ``p`` the physical parameters in SI, in the order of :attr:`Model.parameters`.

Dimensionless groups are computed from ``p`` inside the functions, so every continuous
parameter stays symbolic (sweeps, continuation and parametric optimisation need no
rebuild). Structural choices are fixed when the model is built.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import casadi as ca
import numpy as np

from .exceptions import ModelError
from .parameters import ParameterSpec
from .quantities import QUANTITIES, Quantity, quantity


@dataclass(frozen=True)
class Variable:
    """A named state, control or output.

    Parameters
    ----------
    name
        Unique name within its group, e.g. ``"gamma"`` or ``"tension_B+"``.
    quantity
        Name of its physical quantity (see :mod:`laksa_ocp.quantities`).
    description
        One line saying what it is.
    size
        Number of components (3 for a vector in Earth axes).
    derivative_of
        For a control that is the time derivative of another control, that control's
        name (laws and the optimal-control layer keep them consistent).
    """

    name: str
    quantity: str
    description: str
    size: int = 1
    derivative_of: str | None = None

    @property
    def unit(self) -> str:
        """SI unit of the variable."""
        return quantity(self.quantity).unit


def _check_unique(kind: str, names: Sequence[str], model: str) -> None:
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise ModelError(f"model '{model}': duplicate {kind} name '{n}'")
        seen.add(n)


class _NamesOf:
    """Read-only attribute: the names of the entries of another attribute, in order (a
    new list at each access)."""

    def __init__(self, attribute: str):
        self.attribute = attribute
        self.__doc__ = f"Names of :attr:`{attribute}`, in order."

    def __get__(self, obj: Any, owner: type | None = None) -> list[str]:
        if obj is None:
            return self  # type: ignore[return-value]  # the descriptor itself, for introspection
        return [v.name for v in getattr(obj, self.attribute)]


class _CountOf:
    """Read-only attribute: the number of entries of another attribute."""

    def __init__(self, attribute: str):
        self.attribute = attribute
        self.__doc__ = f"Number of :attr:`{attribute}`."

    def __get__(self, obj: Any, owner: type | None = None) -> int:
        if obj is None:
            return self  # type: ignore[return-value]  # the descriptor itself, for introspection
        return len(getattr(obj, self.attribute))


@dataclass(frozen=True)
class Model:
    """An immutable symbolic model ``dy/dtau = g(tau, y, u, p)``.

    Attributes
    ----------
    name
        Registry name, e.g. ``"kite_surf"``.
    states, controls, outputs
        Named variables (scalars for states and controls).
    parameters
        Parameter schema; ``p`` is ordered as this tuple.
    ode
        ``Function(t, y, u, p) -> ydot``.
    implicit
        ``Function(t, y, u, p) -> (E, f)`` with ``E(y) ydot = f``; for Lagrangian
        systems ``E = blkdiag(I, M(q))`` and ``f = [qdot; F]``.
    output_function
        ``Function(t, y, u, p) -> one output per entry of`` :attr:`outputs`.
    scales
        ``Function(p) -> (length, time, force)``: the reference scales in SI.
    energy
        ``Function(t, y, u, p) -> (kinetic, potential)`` or ``None``.
    output_function_implicit
        ``Function(t, y, u, p, ydot) -> outputs`` or ``None``: the outputs with the state
        derivative given instead of solved for (collocation passes the polynomial's
        derivative, so no mass matrix is factorised inside the NLP).
    n_coordinates
        Number of generalised coordinates ``q`` when ``y = [q; qdot]``, else 0.
    nominal_controls
        Control values used when nothing else is given (trim defaults).
    trim_guess
        Default initial guess of an equilibrium (state vector).
    trim_presolve
        Optional subset trim ``(free_states, residuals)`` solved first from the guess
        when a full-state trim is asked for (plain Newton, no line search); its solution
        starts the full Newton. Used
        where the full Newton from the raw guess wanders off (e.g. KiteElastic: LAKSA's
        symmetric unknowns, as the lateral block is singular somewhere along the path).
    options
        The build options the model was made with (quirk switches etc.).
    citation
        The publication the model follows.
    """

    name: str
    states: tuple[Variable, ...]
    controls: tuple[Variable, ...]
    parameters: tuple[ParameterSpec, ...]
    outputs: tuple[Variable, ...]
    ode: ca.Function
    implicit: ca.Function
    output_function: ca.Function
    scales: ca.Function
    energy: ca.Function | None = None
    output_function_implicit: ca.Function | None = None
    n_coordinates: int = 0
    nominal_controls: Mapping[str, float] = field(default_factory=dict)
    trim_guess: tuple[float, ...] = ()
    trim_presolve: tuple[tuple[str, ...], tuple[str, ...]] | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    citation: str = ""

    def __post_init__(self) -> None:
        _check_unique("state", self.state_names, self.name)
        _check_unique("control", self.control_names, self.name)
        _check_unique("output", self.output_names, self.name)
        _check_unique("parameter", self.parameter_names, self.name)
        for group in (self.states, self.controls, self.outputs):
            for v in group:
                if v.quantity not in QUANTITIES:
                    raise ModelError(
                        f"model '{self.name}': variable '{v.name}' has unknown quantity '{v.quantity}'"
                    )
        for c in self.controls:
            if c.derivative_of is not None and c.derivative_of not in self.control_names:
                raise ModelError(
                    f"model '{self.name}': control '{c.name}' is the derivative of unknown "
                    f"control '{c.derivative_of}'"
                )
        sizes = (self.n_states, self.n_controls, self.n_parameters)
        for fname in ("ode", "implicit", "output_function"):
            f = getattr(self, fname)
            if f.n_in() != 4:
                raise ModelError(f"model '{self.name}': {fname} must take (t, y, u, p)")
            if f.has_free():
                raise ModelError(f"model '{self.name}': {fname} has free symbols")
            for i, n in enumerate(sizes, start=1):
                if f.size1_in(i) != n:
                    raise ModelError(
                        f"model '{self.name}': {fname} input {i} has size {f.size1_in(i)}, expected {n}"
                    )
        if self.ode.size1_out(0) != self.n_states:
            raise ModelError(f"model '{self.name}': ode output size != number of states")
        fi = self.output_function_implicit
        if fi is not None and (fi.n_in() != 5 or fi.n_out() != len(self.outputs) or fi.has_free()):
            raise ModelError(f"model '{self.name}': output_function_implicit must map (t, y, u, p, ydot)")
        if self.output_function.n_out() != len(self.outputs):
            raise ModelError(f"model '{self.name}': output function/outputs mismatch")
        for k, v in enumerate(self.outputs):
            if self.output_function.numel_out(k) != v.size:
                raise ModelError(f"model '{self.name}': output '{v.name}' has wrong size")
        for k in self.nominal_controls:
            if k not in self.control_names:
                raise ModelError(f"model '{self.name}': nominal control '{k}' unknown")
        object.__setattr__(self, "nominal_controls", MappingProxyType(dict(self.nominal_controls)))
        object.__setattr__(self, "options", MappingProxyType(dict(self.options)))

    # -- names and sizes -------------------------------------------------------------
    state_names = _NamesOf("states")
    control_names = _NamesOf("controls")
    output_names = _NamesOf("outputs")
    parameter_names = _NamesOf("parameters")
    n_states = _CountOf("states")
    n_controls = _CountOf("controls")
    n_parameters = _CountOf("parameters")

    def state_index(self, name: str) -> int:
        """Position of state ``name`` in ``y``."""
        try:
            return self.state_names.index(name)
        except ValueError:
            raise KeyError(f"model '{self.name}' has no state '{name}'") from None

    def control_index(self, name: str) -> int:
        """Position of control ``name`` in ``u``."""
        try:
            return self.control_names.index(name)
        except ValueError:
            raise KeyError(f"model '{self.name}' has no control '{name}'") from None

    def output(self, name: str) -> Variable:
        """The output variable called ``name``."""
        for v in self.outputs:
            if v.name == name:
                return v
        raise KeyError(f"model '{self.name}' has no output '{name}'; see model.output_names")

    # -- numbers ---------------------------------------------------------------------
    def control_vector(self, values: Mapping[str, float] | None, p: np.ndarray) -> np.ndarray:
        """Dimensionless control vector from SI ``values``.

        Controls not given take their nominal values; rates not given are zero.
        """
        u = np.zeros(self.n_controls)
        merged = dict(self.nominal_controls)
        merged.update(values or {})
        for k, v in merged.items():
            i = self.control_index(k)
            u[i] = float(v) / self.si_factor(self.controls[i].quantity, p)
        return u

    def reference_scales(self, p: np.ndarray) -> tuple[float, float, float]:
        """(length [m], time [s], force [N]) for the parameter vector ``p``."""
        key = np.asarray(p, dtype=float).tobytes()
        last = self.__dict__.get("_last_scales")  # one CasADi call costs ~0.1 ms
        if last is None or last[0] != key:
            last = (key, tuple(float(x) for x in self.scales(p)))
            self.__dict__["_last_scales"] = last
        return last[1]

    def si_factor(self, quantity_name: str, p: np.ndarray) -> float:
        """Factor turning a dimensionless value of ``quantity_name`` into SI."""
        q: Quantity = quantity(quantity_name)
        return q.scale(*self.reference_scales(p))

    def rhs(self, t: float, y: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Numeric ``dy/dtau`` (convenience wrapper of :attr:`ode`)."""
        return np.asarray(self.ode(t, y, u, p)).ravel()

    def evaluate_outputs(
        self, t: float, y: np.ndarray, u: np.ndarray, p: np.ndarray, *, si: bool = True
    ) -> dict[str, np.ndarray]:
        """All outputs at one point, in SI (default) or dimensionless."""
        vals = self.output_function(t, y, u, p)
        vals = vals if isinstance(vals, (list, tuple)) else [vals]
        scales = self.reference_scales(p) if si else None
        out = {}
        for v, x in zip(self.outputs, vals, strict=True):
            a = np.asarray(x).ravel()
            if scales is not None:
                a = a * quantity(v.quantity).scale(*scales)
            out[v.name] = a if v.size > 1 else a[0]
        return out
