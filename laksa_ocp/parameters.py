"""Parameter schemas and validated parameter sets.

A model declares its parameters as :class:`ParameterSpec` entries (dotted name, SI unit,
description, allowed range); a :class:`ParameterSet` holds checked values in that order
(the ``p`` of every model function). Parameter files are read by
:mod:`laksa_ocp.inputs.parameters`. Every failure raises
:class:`~laksa_ocp.exceptions.ParameterError` naming the file, the key and the allowed
range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .exceptions import ParameterError


@dataclass(frozen=True)
class ParameterSpec:
    """Schema entry of one physical parameter.

    Parameters
    ----------
    name
        Dotted name, ``"<table>.<key>"``.
    unit
        SI unit of the value the model uses.
    description
        What the parameter is.
    minimum, maximum
        Allowed closed range (``-inf``/``inf`` for none).
    positive
        If true the value must be strictly greater than ``minimum``.
    """

    name: str
    unit: str
    description: str
    minimum: float = -math.inf
    maximum: float = math.inf
    positive: bool = False

    def range_text(self) -> str:
        lo = "(" if self.positive else "["
        return f"{lo}{self.minimum:g}, {self.maximum:g}]"

    def check(self, value: Any, *, file: str | None = None) -> float:
        """Return ``value`` as a float or raise a :class:`ParameterError`."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(
                f"value must be a real number in {self.range_text()} {self.unit}, "
                f"got {value!r} ({type(value).__name__})",
                file=file,
                key=self.name,
            )
        v = float(value)
        low_ok = v > self.minimum if self.positive else v >= self.minimum
        if not math.isfinite(v) or not low_ok or v > self.maximum:
            raise ParameterError(
                f"value {v:g} {self.unit} is outside the allowed range {self.range_text()} {self.unit}",
                file=file,
                key=self.name,
            )
        return v


class ParameterSet(Mapping[str, float]):
    """Validated parameter values in the schema's SI units.

    Behaves as a read-only mapping from dotted name to value; :meth:`vector` gives the
    ``p`` argument of the model functions.
    """

    def __init__(
        self,
        specs: Iterable[ParameterSpec],
        values: Mapping[str, float],
        *,
        source: str | None = None,
        sources: Mapping[str, str] | None = None,
    ):
        self._specs = tuple(specs)
        names = [s.name for s in self._specs]
        missing = [n for n in names if n not in values]
        if missing:
            raise ParameterError(f"missing parameter(s): {', '.join(missing)}", file=source, key=missing[0])
        unknown = [k for k in values if k not in names]
        if unknown:
            raise ParameterError(
                f"unknown parameter(s): {', '.join(unknown)}; allowed: {', '.join(names)}",
                file=source,
                key=unknown[0],
            )
        self._values = {s.name: s.check(values[s.name], file=source) for s in self._specs}
        self.source = source
        self.sources = dict(sources or {})

    def __getitem__(self, key: str) -> float:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    @property
    def specs(self) -> tuple[ParameterSpec, ...]:
        return self._specs

    def vector(self) -> np.ndarray:
        """Values in schema order (the model's ``p``)."""
        return np.array([self._values[s.name] for s in self._specs])

    def replace(self, changes: Mapping[str, float], *, source: str | None = None) -> ParameterSet:
        """A new set with ``changes`` applied (validated like a file)."""
        for k in changes:
            if k not in self._values:
                raise ParameterError(
                    f"unknown parameter; allowed: {', '.join(self._values)}",
                    file=source or self.source,
                    key=k,
                )
        new = dict(self._values)
        new.update(changes)
        return ParameterSet(self._specs, new, source=source or self.source, sources=self.sources)

    def __repr__(self) -> str:
        return f"ParameterSet({len(self)} values from {self.source!r})"
