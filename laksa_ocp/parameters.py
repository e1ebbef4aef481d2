"""Parameter schemas and validated parameter sets loaded from TOML.

A parameter file groups values in tables; every value is an inline table with its value,
its unit and (recommended) its source::

    [kite]
    mass = { value = 3.4, unit = "kg", source = "Table 1" }

Keys are addressed by their dotted name (``"kite.mass"``). Loading checks that every key
of the model's schema is present, that no unknown key is present, that each value is a
real number in the allowed range and that its unit is the schema's (angles may also be
given in ``deg``). Every failure raises :class:`~laksa_ocp.exceptions.ParameterError`
naming the file, the key and the allowed range.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from .exceptions import ParameterError

# Units accepted in place of a schema unit, with the factor to the schema unit.
UNIT_ALTERNATIVES: dict[str, dict[str, float]] = {
    "rad": {"rad": 1.0, "deg": math.pi / 180.0},
    "rad/s": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": math.pi / 30.0},
    "rad/s^2": {"rad/s^2": 1.0, "deg/s^2": math.pi / 180.0},
    "rad/s^3": {"rad/s^3": 1.0, "deg/s^3": math.pi / 180.0},
}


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


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning every failure into a :class:`ParameterError`."""
    path = Path(path)
    try:
        text = path.read_bytes()
    except OSError as exc:
        raise ParameterError(f"cannot read file: {exc.strerror}", file=str(path)) from None
    try:
        return tomllib.loads(text.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"not a valid TOML file: {exc}", file=str(path)) from None


def parse_quantity(entry: Any, spec: ParameterSpec, *, file: str | None) -> float:
    """Turn ``{value=..., unit=...}`` into a number in the schema unit."""
    if not isinstance(entry, dict):
        raise ParameterError(
            f'expected an inline table {{ value = ..., unit = "{spec.unit}" }}, got {entry!r}',
            file=file,
            key=spec.name,
        )
    extra = set(entry) - {"value", "unit", "source", "note"}
    if extra:
        raise ParameterError(
            f"unknown field(s) {sorted(extra)}; allowed: value, unit, source, note",
            file=file,
            key=spec.name,
        )
    if "value" not in entry:
        raise ParameterError("missing 'value'", file=file, key=spec.name)
    unit = entry.get("unit")
    allowed = UNIT_ALTERNATIVES.get(spec.unit, {spec.unit: 1.0})
    if unit not in allowed:
        raise ParameterError(
            f"unit {unit!r} not allowed; use one of {sorted(allowed)}", file=file, key=spec.name
        )
    value = entry["value"]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        spec.check(value, file=file)  # raises with the range in the message
    return float(value) * allowed[unit]


def parameters_from_tables(
    data: Mapping[str, Any], specs: Iterable[ParameterSpec], *, file: str | None = None
) -> ParameterSet:
    """Validate nested TOML tables against ``specs``.

    The optional top-level table ``[about]`` holds free text and is ignored.
    """
    specs = tuple(specs)
    by_name = {s.name: s for s in specs}
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for table, content in data.items():
        if table == "about":
            continue
        if not isinstance(content, dict):
            raise ParameterError(
                "top-level entries must be tables such as [kite]; got a plain value",
                file=file,
                key=table,
            )
        for key, entry in content.items():
            name = f"{table}.{key}"
            if name not in by_name:
                allowed = ", ".join(s.name for s in specs)
                raise ParameterError(f"unknown parameter; allowed: {allowed}", file=file, key=name)
            values[name] = parse_quantity(entry, by_name[name], file=file)
            if isinstance(entry, dict) and "source" in entry:
                sources[name] = str(entry["source"])
    return ParameterSet(specs, values, source=file, sources=sources)


def load_parameters(path: str | Path, specs: Iterable[ParameterSpec]) -> ParameterSet:
    """Load and validate a parameter file.

    Parameters
    ----------
    path
        TOML file in the format described in this module.
    specs
        The model's parameter schema (``model.parameters``).

    Raises
    ------
    ParameterError
        For an unreadable or non-TOML file, a missing or unknown key, a value of the wrong
        type or unit, or a value outside its range.
    """
    return parameters_from_tables(read_toml(path), specs, file=str(path))
