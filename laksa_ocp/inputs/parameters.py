"""Parameter files: tables of values with units, checked against a model's schema.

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
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ..exceptions import ParameterError
from ..parameters import ParameterSet, ParameterSpec
from .toml import read_toml

# Units accepted in place of a schema unit, with the factor to the schema unit.
UNIT_ALTERNATIVES: dict[str, dict[str, float]] = {
    "rad": {"rad": 1.0, "deg": math.pi / 180.0},
    "rad/s": {"rad/s": 1.0, "deg/s": math.pi / 180.0, "rpm": math.pi / 30.0},
    "rad/s^2": {"rad/s^2": 1.0, "deg/s^2": math.pi / 180.0},
    "rad/s^3": {"rad/s^3": 1.0, "deg/s^3": math.pi / 180.0},
}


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
