"""Strict reading of TOML files and tables: every error names the file and the dotted key."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomllib

from ..exceptions import ParameterError, ProblemError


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


class Reader:
    """Strict access to one TOML table, with errors naming file and key."""

    def __init__(self, data: Mapping[str, Any], file: str, prefix: str):
        if not isinstance(data, Mapping):
            raise ProblemError("expected a table", file=file, key=prefix)
        self.data, self.file, self.prefix = data, file, prefix
        self.used: set[str] = set()

    def key(self, k: str) -> str:
        return f"{self.prefix}.{k}" if self.prefix else k

    def get(self, k: str, kind: type | tuple, default: Any = ..., *, choices: tuple | None = None):
        self.used.add(k)
        if k not in self.data:
            if default is ...:
                raise ProblemError("missing key", file=self.file, key=self.key(k))
            return default
        v = self.data[k]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        ok = isinstance(v, kinds) and not (isinstance(v, bool) and bool not in kinds)
        if not ok:
            names = "/".join(t.__name__ for t in kinds)
            raise ProblemError(f"expected {names}, got {v!r}", file=self.file, key=self.key(k))
        if choices is not None and v not in choices:
            raise ProblemError(
                f"value {v!r} not allowed; choose one of {', '.join(map(str, choices))}",
                file=self.file,
                key=self.key(k),
            )
        return v

    def number(self, k: str, default: Any = ..., *, minimum: float = -math.inf, positive=False):
        v = self.get(k, (int, float), default)
        if v is default and default is not ...:
            return v
        v = float(v)
        if not math.isfinite(v) or v < minimum or (positive and v <= minimum):
            rng = f"({minimum:g}, inf)" if positive else f"[{minimum:g}, inf)"
            raise ProblemError(f"value {v:g} outside {rng}", file=self.file, key=self.key(k))
        return v

    def strings(self, k: str, default: Any = ..., *, what: str = "strings", nonempty: bool = False):
        """A list of strings as a tuple (``nonempty``: at least one); ``what`` names
        them in the error."""
        v = self.get(k, list, default)
        if v is default and default is not ...:
            return v
        if (nonempty and not v) or not all(isinstance(e, str) for e in v):
            some = "a non-empty" if nonempty else "a"
            raise ProblemError(f"expected {some} list of {what}", file=self.file, key=self.key(k))
        return tuple(v)

    def sub(self, k: str, default: Any = ...) -> Reader:
        v = self.get(k, dict, {} if default is not ... else ...)
        return Reader(v, self.file, self.key(k))

    def finish(self) -> None:
        extra = [k for k in self.data if k not in self.used]
        if extra:
            raise ProblemError(
                f"unknown key(s) {', '.join(extra)}; allowed here: {', '.join(sorted(self.used))}",
                file=self.file,
                key=self.key(extra[0]),
            )


TIME_UNITS = ("s", "tau")
UNIT_FACTORS = {"s": 1.0, "rad/s": 1.0, "m": 1.0, "rad": 1.0, "deg": math.pi / 180, "-": 1.0}


def time_value(r: Reader, k: str, time_scale: float, default: Any = ..., *, positive: bool = False) -> Any:
    """Read a time ``{ value = x, unit = "tau" | "s" }`` as dimensionless tau.

    ``default`` is returned when the key is absent (required when not given);
    ``positive`` rejects zero.
    """
    if k not in r.data and default is not ...:
        r.used.add(k)
        return default
    sub = r.sub(k)
    val = sub.number("value", positive=positive, minimum=0.0)
    unit = sub.get("unit", str, choices=TIME_UNITS)
    sub.finish()
    return val if unit == "tau" else val / time_scale


def si_value(r: Reader, k: str, units: tuple[str, ...], default: Any = ...) -> float:
    """Read ``{ value = x, unit = "u" }`` (or a bare number for '-') in SI."""
    if k not in r.data and default is not ...:
        r.used.add(k)
        return default
    v = r.get(k, (dict, int, float))
    if isinstance(v, dict):
        sub = Reader(v, r.file, r.key(k))
        val = sub.number("value")
        unit = sub.get("unit", str, choices=units)
        sub.finish()
        return val * UNIT_FACTORS.get(unit, 1.0)
    if "-" not in units:
        raise ProblemError(
            f'give a value with its unit, e.g. {{ value = {v}, unit = "{units[0]}" }}',
            file=r.file,
            key=r.key(k),
        )
    return float(v)
