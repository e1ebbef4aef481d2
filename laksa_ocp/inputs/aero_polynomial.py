"""The ``[aero_polynomial]`` table of a parameter file (format in
:mod:`laksa_ocp.mechanics.aero_polynomial`): checked, folded into slot values."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..exceptions import ParameterError
from ..mechanics.aero import COEFFICIENTS
from ..mechanics.aero_polynomial import (
    ANGLE_DEFINITIONS,
    DATA_INPUTS,
    FRAMES,
    MAX_COEFFICIENT,
    META_KEYS,
    RATE_NORMALISATIONS,
    TABLE,
    parameter_specs,
    slot_name,
)


@dataclass(frozen=True)
class PolynomialData:
    """A validated ``[aero_polynomial]`` table.

    Attributes
    ----------
    values
        Nonzero slot values by parameter name (ascending powers folded, ``alpha`` moved
        into ``constant``), plus the four range values in rad.
    sources
        Source text by parameter name, where the file gives one.
    degree
        Highest power of alpha the data needs.
    angles, rates
        The data's flow-angle definition and rate normalisation.
    """

    values: Mapping[str, float]
    sources: Mapping[str, str]
    degree: int
    angles: str
    rates: str

    def build_options(self) -> dict[str, Any]:
        """KiteFlex build options implied by the data (degree at least 2)."""
        return {
            "aero": "polynomial",
            "aero_angles": self.angles,
            "aero_full": self.rates == "airspeed",
            "aero_degree": max(2, self.degree),
        }

    def parameter_values(self, degree: int, *, file: str | None = None) -> dict[str, float]:
        """Every slot of a build of ``degree`` (zeros where the data has none)."""
        if self.degree > degree:
            raise ParameterError(
                f"the data need alpha polynomials of degree {self.degree}; the model was built "
                f"with aero_degree = {degree} (allowed: build with aero_degree >= {self.degree})",
                file=file,
                key=TABLE,
            )
        out = {s.name: 0.0 for s in parameter_specs(degree)}
        out.update(self.values)
        return out


def _choice(table: Mapping[str, Any], key: str, choices: tuple[str, ...], file: str | None) -> str:
    if key not in table:
        raise ParameterError(
            f"missing key; allowed values: {', '.join(choices)}", file=file, key=f"{TABLE}.{key}"
        )
    v = table[key]
    if v not in choices:
        raise ParameterError(
            f"value {v!r} not allowed; choose one of {', '.join(choices)}", file=file, key=f"{TABLE}.{key}"
        )
    return v


def _entry(
    entry: Any, key: str, file: str | None, *, unit_required: bool = False
) -> tuple[list, str | None, str]:
    """``(numbers, source, unit)`` of a list entry or an inline table ``{value = [...]}``."""
    unit = "-"
    source = None
    if isinstance(entry, dict):
        allowed = {"value", "source", "note"} | ({"unit"} if unit_required else set())
        extra = set(entry) - allowed
        if extra:
            raise ParameterError(
                f"unknown field(s) {sorted(extra)}; allowed: {', '.join(sorted(allowed))}", file=file, key=key
            )
        if "value" not in entry:
            raise ParameterError("missing 'value'", file=file, key=key)
        source = str(entry["source"]) if "source" in entry else None
        if unit_required:
            if "unit" not in entry:
                raise ParameterError("missing 'unit'; allowed: rad, deg", file=file, key=key)
            unit = entry["unit"]
        entry = entry["value"]
    elif unit_required:
        raise ParameterError(
            'expected an inline table { value = [lo, hi], unit = "deg" }', file=file, key=key
        )
    if not isinstance(entry, list) or not entry:
        raise ParameterError(f"expected a non-empty list of numbers, got {entry!r}", file=file, key=key)
    for k, v in enumerate(entry):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"entry {k} is {v!r}; expected a finite real number", file=file, key=key)
    return [float(v) for v in entry], source, unit


def _range(table: Mapping[str, Any], name: str, file: str | None) -> tuple[float, float, str | None]:
    key = f"{TABLE}.{name}"
    if name not in table:
        raise ParameterError('missing key; expected { value = [lo, hi], unit = "deg" }', file=file, key=key)
    vals, source, unit = _entry(table[name], key, file, unit_required=True)
    factor = {"rad": 1.0, "deg": math.pi / 180}.get(unit)
    if factor is None:
        raise ParameterError(f"unit {unit!r} not allowed; use one of deg, rad", file=file, key=key)
    if len(vals) != 2:
        raise ParameterError(f"expected two numbers [lo, hi], got {len(vals)}", file=file, key=key)
    lo, hi = (v * factor for v in vals)
    if not -math.pi / 2 < lo < hi < math.pi / 2:
        raise ParameterError(
            f"range [{vals[0]:g}, {vals[1]:g}] {unit} not allowed: need -90 deg < lo < hi < 90 deg",
            file=file,
            key=key,
        )
    return lo, hi, source


def read_polynomial_table(table: Any, *, file: str | None = None) -> PolynomialData:
    """Validate an ``[aero_polynomial]`` table (see the module docstring).

    Raises
    ------
    ParameterError
        Naming the file and the dotted key, for a missing or unknown key, a wrong frame,
        angle definition or rate normalisation, a non-numeric or non-finite entry, a
        coefficient outside ``[-1e4, 1e4]`` or an invalid range.
    """
    if not isinstance(table, dict):
        raise ParameterError("expected a table [aero_polynomial]", file=file, key=TABLE)
    _choice(table, "frame", FRAMES, file)
    angles = _choice(table, "angles", ANGLE_DEFINITIONS, file)
    rates = _choice(table, "rates", RATE_NORMALISATIONS, file)
    values: dict[str, float] = {}
    sources: dict[str, str] = {}
    for name in ("alpha", "beta"):
        lo, hi, source = _range(table, f"{name}_range", file)
        values[f"{TABLE}.{name}_min"], values[f"{TABLE}.{name}_max"] = lo, hi
        if source:
            sources[f"{TABLE}.{name}_min"] = sources[f"{TABLE}.{name}_max"] = source
    degree = 0
    for coef, rows in table.items():
        if coef in META_KEYS:
            continue
        if coef not in COEFFICIENTS:
            raise ParameterError(
                f"unknown key; allowed: {', '.join(META_KEYS + COEFFICIENTS)}",
                file=file,
                key=f"{TABLE}.{coef}",
            )
        if not isinstance(rows, dict):
            raise ParameterError(f"expected a table [{TABLE}.{coef}]", file=file, key=f"{TABLE}.{coef}")
        for inp, entry in rows.items():
            key = f"{TABLE}.{coef}.{inp}"
            if inp not in DATA_INPUTS:
                raise ParameterError(f"unknown input; allowed: {', '.join(DATA_INPUTS)}", file=file, key=key)
            ks, source, _ = _entry(entry, key, file)
            group, shift = ("constant", 1) if inp == "alpha" else (inp, 0)
            for k, v in enumerate(ks):
                if abs(v) > MAX_COEFFICIENT:
                    raise ParameterError(
                        f"coefficient {v:g} (entry {k}) outside the allowed range "
                        f"[{-MAX_COEFFICIENT:g}, {MAX_COEFFICIENT:g}] (per rad, not per degree?)",
                        file=file,
                        key=key,
                    )
                name = slot_name(coef, group, k + shift)
                values[name] = values.get(name, 0.0) + v
                if source:
                    sources[name] = source
                if v != 0.0:
                    degree = max(degree, k + shift)
    return PolynomialData(values=values, sources=sources, degree=degree, angles=angles, rates=rates)
