"""Checks of arguments before any work, and the documented limits of structural options.

Every public entry point (the CLI flags, :class:`~laksa_ocp.problems.Problem` methods,
the problem reader) checks its numbers here first, so a bad value ends in one line that
names the argument and the allowed range (:class:`ArgumentError`) instead of a failure
deep inside CasADi or SUNDIALS.

Structural options have a cost that grows quickly (the symbolic model, the NLP, the
compiled kernels), so they have upper bounds:

==================================  ========  ============================================
option                              maximum   why
==================================  ========  ============================================
``kite_flex`` ``n_rods``            ``40``    the Lagrangian model's build time grows
                                              faster than ``n_rods**2`` (40 rods: 166
                                              states, about 9 s of CPU to build)
``kite_flex`` ``rotors``            ``8``     on-board rotors of a fly-gen drone
``kite_elastic`` states             ``2000``  12 per kite + 6 per lumped tether mass
collocation ``intervals``           ``5000``  NLP size ``intervals x (degree + 1) x states``
collocation ``degree``              ``9``     Radau/Legendre points per interval
mesh refinement passes (``refine``) ``20``    each pass re-solves the NLP
simulation output points            ``1e7``   the trajectory's memory (states and outputs
                                              at every point)
==================================  ========  ============================================
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

from .exceptions import LaksaError
from .inputs.kite_elastic import read_configuration, resolve_configuration

MAX_RODS = 40
MAX_ROTORS = 8
MAX_ELASTIC_STATES = 2000
MAX_INTERVALS = 5000
MAX_DEGREE = 9
MAX_REFINE_PASSES = 20
MAX_OUTPUT_POINTS = 10**7


class ArgumentError(LaksaError, ValueError):
    """A bad argument (a CLI flag or a function argument): the message names it and the
    allowed range."""

    def __init__(self, name: str, message: str):
        self.name, self.detail = name, message
        super().__init__(f"{name}: {message}")

    def renamed(self, name: str) -> ArgumentError:
        """The same error for the argument under another name (e.g. its CLI flag)."""
        return ArgumentError(name, self.detail)


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def finite_number(
    name: str,
    value: Any,
    *,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> float:
    """``value`` as a float, checked finite and in ``[low, high]`` (``(low, high]`` with
    ``low_open``).

    Raises
    ------
    ArgumentError
        Naming ``name`` and the allowed range.
    """
    lo = "(" if low_open else "["
    rng = f"{lo}{low:g}, {high:g}]" if math.isfinite(high) else f"{lo}{low:g}, inf)"
    wanted = "a finite number" + (f" in {rng}" if math.isfinite(low) or math.isfinite(high) else "")
    if not _is_number(value):
        raise ArgumentError(name, f"expected {wanted}, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ArgumentError(name, f"expected {wanted}, got {v:g}")
    if v < low or v > high or (low_open and v == low):
        raise ArgumentError(name, f"{v:g} outside {rng}")
    return v


def positive_number(name: str, value: Any, *, high: float = math.inf) -> float:
    """``value`` checked finite and ``> 0`` (and ``<= high``)."""
    return finite_number(name, value, low=0.0, high=high, low_open=True)


def integer(name: str, value: Any, low: int, high: int | None = None) -> int:
    """``value`` checked to be an integer in ``[low, high]`` (no upper bound if ``None``)."""
    rng = f"[{low}, {high}]" if high is not None else f"[{low}, inf)"
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if not ok and isinstance(value, float) and value.is_integer():
        value, ok = int(value), True
    if not ok:
        raise ArgumentError(name, f"expected an integer in {rng}, got {value!r}")
    v = int(value)
    if v < low or (high is not None and v > high):
        raise ArgumentError(name, f"{v} outside {rng}")
    return v


def optional(check, name: str, value: Any, *args: Any, **kwargs: Any) -> Any:
    """``check(name, value, ...)`` unless ``value`` is ``None`` (the default applies)."""
    return None if value is None else check(name, value, *args, **kwargs)


def structure_limits(model_name: str, options: Mapping[str, Any]) -> None:
    """Check the structural build options of ``model_name`` against the limits in the
    module docstring (before the model is built).

    Raises
    ------
    ArgumentError
        Naming the option and its allowed range.
    """
    if model_name == "kite_flex":
        if "n_rods" in options:
            integer("n_rods", options["n_rods"], 1, MAX_RODS)
        if "rotors" in options:
            integer("rotors", options["rotors"], 0, MAX_ROTORS)
    elif model_name == "kite_elastic" and "configuration" in options:
        n = read_configuration(resolve_configuration(options["configuration"])).topology.n_states
        if n > MAX_ELASTIC_STATES:
            raise ArgumentError(
                "configuration",
                f"{n} states (12 per kite + 6 per lumped mass) outside [1, {MAX_ELASTIC_STATES}]",
            )
