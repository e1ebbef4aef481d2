"""KiteFlex parameter files: the flat tables plus an optional ``[aero_polynomial]`` table.

A file with an ``[aero_polynomial]`` table (format in
:mod:`laksa_ocp.mechanics.aero_polynomial`, read by
:mod:`laksa_ocp.inputs.aero_polynomial`) implies the build options
``aero = "polynomial"``, ``aero_angles``, ``aero_full`` (the rate normalisation) and
``aero_degree``; a file without it is read exactly as before (LAKSA's derivatives).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..exceptions import ParameterError
from ..mechanics.aero_polynomial import TABLE
from ..parameters import ParameterSet, ParameterSpec
from .aero_polynomial import read_polynomial_table
from .parameters import parameters_from_tables
from .toml import read_toml


def structure_options(path: Path) -> dict[str, Any]:
    """Build options implied by the file (empty for a file without ``[aero_polynomial]``)."""
    data = read_toml(path)
    if TABLE not in data:
        return {}
    return read_polynomial_table(data[TABLE], file=str(path)).build_options()


def _degree(poly_names: set[str]) -> int:
    return sum(1 for n in poly_names if n.startswith(f"{TABLE}.CX_constant_")) - 1


def read_parameters(path: str | Path, specs: Iterable[ParameterSpec]) -> ParameterSet:
    """Load and validate a KiteFlex parameter file against a build's schema ``specs``.

    Raises
    ------
    ParameterError
        As :func:`laksa_ocp.inputs.parameters.load_parameters`, and for an ``[aero_polynomial]``
        table that is invalid, missing (polynomial build), present in a file read for a
        LAKSA-aero build, or whose rate normalisation or degree does not match the build.
    """
    file = str(path)
    data = read_toml(path)
    specs = tuple(specs)
    poly_names = {s.name for s in specs if s.name.startswith(f"{TABLE}.")}
    if TABLE in data and not poly_names:
        raise ParameterError(
            "the file has an [aero_polynomial] table but the model was built with aero = 'laksa'; "
            "build it with aero = 'polynomial' (or load the file through its problem)",
            file=file,
            key=TABLE,
        )
    if poly_names and TABLE not in data:
        raise ParameterError(
            "missing table [aero_polynomial]: the model was built with aero = 'polynomial'",
            file=file,
            key=TABLE,
        )
    flat = {k: v for k, v in data.items() if k != TABLE}
    if not poly_names:
        return parameters_from_tables(flat, specs, file=file)
    table = read_polynomial_table(data[TABLE], file=file)
    wants_reference = any(s.name == "aero.reference_speed" for s in specs)
    if wants_reference != (table.rates == "reference_speed"):
        built = "reference_speed (aero_full = false)" if wants_reference else "airspeed (aero_full = true)"
        raise ParameterError(
            f"rates = {table.rates!r} in the data, but the model normalises the rates with {built}",
            file=file,
            key=f"{TABLE}.rates",
        )
    base = parameters_from_tables(flat, [s for s in specs if s.name not in poly_names], file=file)
    values = {**dict(base), **table.parameter_values(_degree(poly_names), file=file)}
    return ParameterSet(specs, values, source=file, sources={**base.sources, **table.sources})
