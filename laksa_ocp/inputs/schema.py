"""Read an option block (a dataclass declared with :mod:`laksa_ocp.options`) from a
TOML table: every key checked (unknown keys rejected, types, ranges and choices checked),
every error naming the file and the dotted key."""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from ..exceptions import ProblemError
from ..options import Key, field_default, fields_of
from .toml import Reader, time_value

T = TypeVar("T")


def _split_optional(tp: Any) -> tuple[Any, bool]:
    args = typing.get_args(tp)
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else Any), True
    return tp, False


def _fail(r: Reader, name: str, text: str) -> ProblemError:
    return ProblemError(text, file=r.file, key=r.key(name))


def _check_range(r: Reader, name: str, v: float, meta: dict) -> None:
    lo, hi, positive = meta.get("minimum"), meta.get("maximum"), meta.get("positive", False)
    ok = math.isfinite(v) or (hi is None and v == math.inf)
    if lo is not None:
        ok = ok and (v > lo if positive else v >= lo)
    if hi is not None:
        ok = ok and v <= hi
    if not ok:
        k = Key(name, "", None, False, lo, hi, positive, None, None, "")
        raise _fail(r, name, f"value {v:g} outside {k.range_text() or '(finite)'}")


def _number(r: Reader, name: str, raw: Any, integer: bool, meta: dict) -> float | int:
    unit = meta.get("unit")
    if isinstance(raw, dict) and unit not in (None, "time"):
        sub = Reader(raw, r.file, r.key(name))
        raw = sub.get("value", (int, float))
        sub.get("unit", str, choices=(unit,))
        sub.finish()
    kinds = (int,) if integer else (int, float)
    if isinstance(raw, bool) or not isinstance(raw, kinds):
        what = "an integer" if integer else "a number"
        raise _fail(r, name, f"expected {what}, got {raw!r}")
    v = int(raw) if integer else float(raw)
    _check_range(r, name, float(v), meta)
    return v


def _value(r: Reader, name: str, tp: Any, meta: dict, time_scale: float | None) -> Any:
    """The value of key ``name`` (present in the table) of type ``tp``."""
    raw = r.data[name]
    tp, optional = _split_optional(tp)
    choices = meta.get("choices")
    if meta.get("unit") == "time":
        if time_scale is None:
            raise ValueError(f"reading {r.key(name)} needs the time scale")
        v = time_value(r, name, time_scale, positive=bool(meta.get("positive")))
        _check_range(r, name, v, meta)
        return v
    r.used.add(name)
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(raw, bool):
            raise _fail(r, name, f"expected true or false, got {raw!r}")
        return raw
    if tp is int or tp is float:
        v = _number(r, name, raw, tp is int, meta)
    elif tp is str:
        if not isinstance(raw, str):
            raise _fail(r, name, f"expected a string, got {raw!r}")
        v = raw
    elif origin is tuple:
        args = typing.get_args(tp)
        item = args[0] if args else Any
        if not isinstance(raw, list):
            raise _fail(r, name, f"expected a list, got {raw!r}")
        if len(args) == 2 and args[1] is Ellipsis or len(args) <= 1:
            items = [_item(r, name, k, x, item) for k, x in enumerate(raw)]
        else:
            if len(raw) != len(args):
                raise _fail(r, name, f"expected a list of {len(args)} entries, got {len(raw)}")
            items = [_item(r, name, k, x, a) for k, (x, a) in enumerate(zip(raw, args, strict=True))]
        v = tuple(items)
    elif origin in (dict, Mapping) or tp in (dict, Mapping) or origin is typing.Mapping:
        if not isinstance(raw, dict):
            raise _fail(r, name, f"expected a table, got {raw!r}")
        args = typing.get_args(tp)
        item = args[1] if len(args) == 2 else Any
        v = {k: _item(r, f"{name}.{k}", None, x, item) for k, x in raw.items()}
    elif tp is Any or (isinstance(tp, type) and isinstance(raw, tp)):
        v = raw  # an object given in code
    else:
        raise TypeError(f"option {r.key(name)}: type {tp!r} cannot be read from a file")
    if choices is not None and v not in choices:
        raise _fail(r, name, f"value {v!r} not allowed; choose one of {', '.join(map(str, choices))}")
    return v


def _item(r: Reader, name: str, index: int | None, x: Any, tp: Any) -> Any:
    where = name if index is None else f"{name}[{index}]"
    if tp is Any:
        return x
    if tp is float or tp is int:
        integer = tp is int
        if isinstance(x, bool) or not isinstance(x, (int,) if integer else (int, float)):
            raise _fail(r, where, f"expected {'an integer' if integer else 'a number'}, got {x!r}")
        if not integer and not math.isfinite(x):
            raise _fail(r, where, f"expected a finite number, got {x!r}")
        return int(x) if integer else float(x)
    if tp is str:
        if not isinstance(x, str):
            raise _fail(r, where, f"expected a string, got {x!r}")
        return x
    if tp is bool:
        if not isinstance(x, bool):
            raise _fail(r, where, f"expected true or false, got {x!r}")
        return x
    return x


def read_fields(
    cls: type, r: Reader, *, time_scale: float | None = None, skip: tuple[str, ...] = ()
) -> dict[str, Any]:
    """The values of the keys of ``cls`` present in the table ``r`` (by field name).

    Keys absent are left out (the dataclass defaults apply); ``skip``: fields read by the
    caller.
    """
    out: dict[str, Any] = {}
    for f, tp, meta in fields_of(cls):
        name = meta.get("key") or f.name
        if f.name in skip:
            continue
        if name not in r.data:
            r.used.add(name)
            if field_default(f) is dataclasses.MISSING:
                raise _fail(r, name, "missing key")
            continue
        out[f.name] = _value(r, name, tp, meta, time_scale)
    return out


def read_block(
    cls: type[T],
    r: Reader,
    *,
    time_scale: float | None = None,
    finish: bool = True,
    **given: Any,
) -> T:
    """The option block ``cls`` from the table ``r``.

    Parameters
    ----------
    cls
        A dataclass (its fields are the keys, see the module docstring).
    r
        The table.
    time_scale
        Seconds per tau, for keys with ``unit="time"``.
    finish
        Reject the keys of the table that no field (nor the caller, through ``r.used``)
        read.
    given
        Values of fields that the caller sets (they are not read).

    Raises
    ------
    ProblemError
        Naming the file and the dotted key: an unknown or missing key, a value of the
        wrong type, outside its range or not among its choices, or a value the block's
        own checks reject.
    """
    values = read_fields(cls, r, time_scale=time_scale, skip=tuple(given))
    if finish:
        r.finish()
    try:
        return cls(**values, **given)
    except (TypeError, ValueError) as exc:
        named = [n for n in values if re.search(rf"\b{re.escape(n)}\b", str(exc))]
        raise ProblemError(str(exc), file=r.file, key=r.key(named[0]) if named else r.prefix) from None


def block_from_mapping(
    cls: type[T], values: Mapping[str, Any], *, where: str = "", file: str | None = None
) -> T:
    """The option block ``cls`` from a mapping given in code (checked as a file would be;
    errors name ``where``)."""
    return read_block(cls, Reader(dict(values), file, where))
