"""KiteElastic configuration files: the structure and every parameter value of a system.

A configuration file (``models/kite_elastic/<name>.toml``) declares the whole system, the
structure (how many kites, which points each tether links, how many lumped masses each
tether has) and the values of every physical parameter, in SI::

    [about]
    title = "..."
    source = "..."

    [reference]
    length = { value = 100.0, unit = "m" }        # L0, the length scale

    [environment]                                  # gravity, air_density, wind_speed, ...
    gravity = { value = 9.81, unit = "m/s^2" }

    [kite_defaults]                                # values shared by every kite
    chord = { value = 1.5, unit = "m" }
    ...
    [[kite]]                                       # one entry per kite (1, 2, ...)
    name = "lower kite"                            # optional; any kite key overrides
    mass = { value = 5.0, unit = "kg" }

    [tether_defaults]                              # values shared by every tether
    natural_length = { value = 100.0, unit = "m" }
    masses = 3                                     # lumped masses (0 = massless spring)
    down_point = { value = [0, 0, 0], unit = "m" } # body axes of the lower kite
    ...
    [[tether]]                                     # one entry per tether (1, 2, ...)
    down = "ground"                                # "ground" (or 0) or a kite number
    up = 1                                         # a kite number
    up_point = { value = [0.75, 2.9, 2.0], unit = "m" }

The lower end of a tether tied to the ground is the anchor ``O`` (``down_point`` must then be
zero); the upper end is always a kite. Inside the model every value is a parameter with a
flat name (``kite_3.mass``, ``tether_5.natural_length``, ``tether_5.up_x``), so it can be
swept or optimised without rebuilding; the structure is fixed at build time.

Every error names the file, the key (``tether[3].up``, numbered from 1) and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..dynamics.kite_elastic import KiteElasticOptions, kite_elastic
from ..dynamics.kite_elastic_config import (
    ENVIRONMENT_PARAMETERS,
    KITE_KEYS,
    MAX_MASSES,
    REFERENCE_PARAMETERS,
    TETHER_KEYS,
    TETHER_POINTS,
    Configuration,
    TetherLink,
    Topology,
    parameter_specs,
)
from ..exceptions import ParameterError
from ..model import Model
from ..model_builder import build_options
from ..parameters import ParameterSet, ParameterSpec
from ..resources import model_file
from .parameters import parse_quantity
from .toml import read_toml


def _table(data: Mapping[str, Any], key: str, file: str, *, required: bool = True) -> dict[str, Any]:
    if key not in data:
        if required:
            raise ParameterError(f"missing table [{key}]", file=file, key=key)
        return {}
    v = data[key]
    if not isinstance(v, dict):
        raise ParameterError(f"expected a table [{key}]", file=file, key=key)
    return v


def _scalar(entry: Any, spec: ParameterSpec, where: str, file: str) -> float:
    """Parse ``{value, unit}`` and check its range, with errors naming ``where``."""
    s = replace(spec, name=where)
    return s.check(parse_quantity(entry, s, file=file), file=file)


def _point(entry: Any, where: str, file: str) -> tuple[float, float, float]:
    if (
        not isinstance(entry, dict)
        or set(entry) - {"value", "unit", "source", "note"}
        or "value" not in entry
    ):
        raise ParameterError('expected { value = [x, y, z], unit = "m" }', file=file, key=where)
    if entry.get("unit") != "m":
        raise ParameterError(f"unit {entry.get('unit')!r} not allowed; use 'm'", file=file, key=where)
    v = entry["value"]
    ok = isinstance(v, list) and len(v) == 3
    ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
    if not ok:
        raise ParameterError(f"expected a list of 3 finite numbers (m), got {v!r}", file=file, key=where)
    return (float(v[0]), float(v[1]), float(v[2]))


def _kite_index(v: Any, where: str, file: str, *, ground: bool) -> int:
    if ground and (v == "ground" or (isinstance(v, int) and not isinstance(v, bool) and v == 0)):
        return 0
    if isinstance(v, int) and not isinstance(v, bool):
        return v
    allowed = '"ground" (0) or a kite number' if ground else "a kite number"
    raise ParameterError(f"expected {allowed}, got {v!r}", file=file, key=where)


def _entries(data: Mapping[str, Any], key: str, file: str) -> list[dict[str, Any]]:
    v = data.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(e, dict) for e in v):
        raise ParameterError(f"expected one or more [[{key}]] tables", file=file, key=key)
    return v


def read_configuration(path: str | Path) -> Configuration:
    """Read and validate a configuration file (format in the module docstring).

    Raises
    ------
    ParameterError
        Naming the file and the key, for a missing or unknown key, a value of the wrong
        type, unit or range, a tether to a kite that does not exist, a kite linked to
        itself, or a kite not connected to the ground.
    """
    path = Path(path)
    file = str(path)
    data = read_toml(path)
    allowed = ("about", "reference", "environment", "kite_defaults", "kite", "tether_defaults", "tether")
    for k in data:
        if k not in allowed:
            raise ParameterError(f"unknown table; allowed: {', '.join(allowed)}", file=file, key=k)
    values: dict[str, float] = {}
    sources: dict[str, str] = {}

    def note_source(name: str, entry: Any) -> None:
        if isinstance(entry, dict) and "source" in entry:
            sources[name] = str(entry["source"])

    for table, specs in (("reference", REFERENCE_PARAMETERS), ("environment", ENVIRONMENT_PARAMETERS)):
        content = _table(data, table, file)
        known = {s.name.split(".", 1)[1]: s for s in specs}
        for key, entry in content.items():
            if key not in known:
                raise ParameterError(
                    f"unknown key; allowed: {', '.join(known)}", file=file, key=f"{table}.{key}"
                )
            values[known[key].name] = _scalar(entry, known[key], f"{table}.{key}", file)
            note_source(known[key].name, entry)
        for key, s in known.items():
            if s.name not in values:
                raise ParameterError("missing key", file=file, key=f"{table}.{key}")

    # kites
    kite_specs = {s.name: s for s in KITE_KEYS}
    kdef = _table(data, "kite_defaults", file, required=False)
    kites = _entries(data, "kite", file)
    names = []
    for k, entry in enumerate(kites, start=1):
        names.append(str(entry.get("name", f"kite {k}")))
        for key in list(kdef) + list(entry):
            if key != "name" and key not in kite_specs:
                src = f"kite[{k}].{key}" if key in entry else f"kite_defaults.{key}"
                raise ParameterError(
                    f"unknown key; allowed: name, {', '.join(kite_specs)}", file=file, key=src
                )
        for key, spec in kite_specs.items():
            where = f"kite[{k}].{key}" if key in entry else f"kite_defaults.{key}"
            raw = entry.get(key, kdef.get(key))
            if raw is None:
                raise ParameterError(
                    "missing key (give it in [kite_defaults] or here)", file=file, key=f"kite[{k}].{key}"
                )
            values[f"kite_{k}.{key}"] = _scalar(raw, spec, where, file)
            note_source(f"kite_{k}.{key}", raw)

    # tethers
    tether_specs = {s.name: s for s in TETHER_KEYS}
    structural = ("down", "up", "masses")
    tkeys = set(tether_specs) | set(TETHER_POINTS) | set(structural)
    tdef = _table(data, "tether_defaults", file, required=False)
    for key in tdef:
        if key not in tkeys - {"down", "up"}:
            raise ParameterError(
                f"unknown key; allowed: {', '.join(sorted(tkeys - {'down', 'up'}))}",
                file=file,
                key=f"tether_defaults.{key}",
            )
    links = []
    for j, entry in enumerate(_entries(data, "tether", file), start=1):
        for key in entry:
            if key not in tkeys:
                raise ParameterError(
                    f"unknown key; allowed: {', '.join(sorted(tkeys))}", file=file, key=f"tether[{j}].{key}"
                )

        def get(key: str, j: int = j, entry: dict = entry) -> tuple[Any, str]:
            if key in entry:
                return entry[key], f"tether[{j}].{key}"
            if key in tdef:
                return tdef[key], f"tether_defaults.{key}"
            raise ParameterError(
                "missing key (give it in [tether_defaults] or here)", file=file, key=f"tether[{j}].{key}"
            )

        for key in ("down", "up"):
            if key not in entry:
                raise ParameterError("missing key", file=file, key=f"tether[{j}].{key}")
        down = _kite_index(entry["down"], f"tether[{j}].down", file, ground=True)
        up = _kite_index(entry["up"], f"tether[{j}].up", file, ground=False)
        raw_m, where_m = get("masses")
        if not isinstance(raw_m, int) or isinstance(raw_m, bool):
            raise ParameterError(
                f"expected an integer in [0, {MAX_MASSES}], got {raw_m!r}", file=file, key=where_m
            )
        links.append(TetherLink(down=down, up=up, masses=raw_m))
        for key, spec in tether_specs.items():
            raw, where = get(key)
            values[f"tether_{j}.{key}"] = _scalar(raw, spec, where, file)
            note_source(f"tether_{j}.{key}", raw)
        for key, scalars in TETHER_POINTS.items():
            raw, where = get(key)
            pt = _point(raw, where, file)
            if key == "down_point" and down == 0 and any(x != 0 for x in pt):
                raise ParameterError(
                    "a tether tied to the ground starts at the anchor O; down_point must be [0, 0, 0]",
                    file=file,
                    key=where,
                )
            for n, x in zip(scalars, pt, strict=True):
                values[f"tether_{j}.{n}"] = x
    topology = Topology(n_kites=len(kites), tethers=tuple(links))
    topology.validate(file=file)
    specs = parameter_specs(topology)
    about = data.get("about", {})
    return Configuration(
        topology=topology,
        values=tuple((s.name, values[s.name]) for s in specs),
        sources=tuple(sources.items()),
        kite_names=tuple(names),
        file=file,
        about=tuple((str(k), str(v)) for k, v in about.items()) if isinstance(about, dict) else (),
    )


def resolve_configuration(name_or_path: str | Path) -> Path:
    """Path of a bundled configuration (``"train_10"``) or of a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    return model_file("kite_elastic", str(name_or_path))


def structure_options(path: str | Path) -> dict[str, Any]:
    """Build options implied by a configuration file (its structure)."""
    return {"configuration": str(path)}


def read_parameters(path: str | Path, specs: Iterable[ParameterSpec]) -> ParameterSet:
    """Parameter values of a configuration file, checked against a model's schema.

    Raises
    ------
    ParameterError
        If the file is invalid or describes another structure than the model's.
    """
    cfg = read_configuration(path)
    specs = tuple(specs)
    if [s.name for s in specs] != [s.name for s in cfg.specs]:
        raise ParameterError(
            "the file describes another structure (kites, tethers) than the model was built with; "
            "build the model from this file (options configuration = <file>)",
            file=str(path),
        )
    return ParameterSet(specs, dict(cfg.values), source=str(path), sources=dict(cfg.sources))


def load_configuration(configuration: str | Path | Configuration) -> Configuration:
    """A :class:`Configuration` from a bundled name, a path, or itself."""
    if isinstance(configuration, Configuration):
        return configuration
    return read_configuration(resolve_configuration(configuration))


def build_kite_elastic(options: KiteElasticOptions | None = None, **kwargs: Any) -> Model:
    """:func:`~laksa_ocp.dynamics.kite_elastic.kite_elastic` of the configuration its
    options name (``configuration``: a bundled name or a file), read here."""
    options = build_options(KiteElasticOptions, options, kwargs)
    return kite_elastic(options, configuration_object=load_configuration(options.configuration))
