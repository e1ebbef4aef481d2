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


def _present(r: Reader, name: str) -> bool:
    return name in r.data


def _value(r: Reader, name: str, tp: Any, meta: dict, default: Any, time_scale: float | None) -> Any:
    """The value of key ``name`` of type ``tp`` (``default`` when absent; ``...``:
    required). Every read goes through the :class:`Reader`, which checks the TOML type,
    the choices and the lower bound and names the key."""
    tp, _ = _split_optional(tp)
    choices, unit = meta.get("choices"), meta.get("unit")
    lo = meta.get("minimum")
    present = _present(r, name)
    if unit == "time":
        if time_scale is None:
            raise ValueError(f"reading {r.key(name)} needs the time scale")
        v = time_value(r, name, time_scale, default, positive=bool(meta.get("positive")))
        if present:
            _check_range(r, name, v, meta)
        return v
    origin = typing.get_origin(tp)
    if tp is bool:
        return r.get(name, bool, default)
    if tp is int:
        v = r.get(name, int, default, choices=choices)
        if present:
            _check_range(r, name, float(v), meta)
        return v
    if tp is float:
        if present and unit is not None and isinstance(r.data[name], dict):
            sub = r.sub(name)
            v = sub.number("value")
            sub.get("unit", str, choices=(unit,))
            sub.finish()
        else:
            minimum = -math.inf if lo is None else lo
            v = r.number(name, default, minimum=minimum, positive=bool(meta.get("positive")))
        if present:
            _check_range(r, name, v, meta)
        return v
    if tp is str:
        return r.get(name, str, default, choices=choices)
    if origin is tuple:
        raw = r.get(name, list, default)
        if not present:
            return raw
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis or len(args) <= 1:
            item = args[0] if args else Any
            return tuple(_item(r, name, k, x, item) for k, x in enumerate(raw))
        if len(raw) != len(args):
            raise _fail(r, name, f"expected a list of {len(args)} entries, got {len(raw)}")
        return tuple(_item(r, name, k, x, a) for k, (x, a) in enumerate(zip(raw, args, strict=True)))
    if origin in (dict, Mapping) or tp in (dict, Mapping):
        raw = r.get(name, dict, default)
        if not present:
            return raw
        args = typing.get_args(tp)
        item = args[1] if len(args) == 2 else Any
        return {k: _item(r, f"{name}.{k}", None, x, item) for k, x in raw.items()}
    r.used.add(name)
    if not present:
        if default is ...:
            raise _fail(r, name, "missing key")
        return default
    raw = r.data[name]
    if tp is Any or (isinstance(tp, type) and isinstance(raw, tp)):
        return raw  # an object given in code
    raise _fail(r, name, f"expected {_type_name(tp)}, got {raw!r} (give it in code)")


def _type_name(tp: Any) -> str:
    return tp.__name__ if isinstance(tp, type) else str(tp)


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
        d = field_default(f)
        value = _value(r, name, tp, meta, ... if d is dataclasses.MISSING else d, time_scale)
        if name in r.data:
            out[f.name] = value  # absent keys: the dataclass applies its own default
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
