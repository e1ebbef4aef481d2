"""Option blocks declared once: frozen dataclasses whose fields say what each key is.

A block of options (``[ocp.collocation]``, ``[simulation]``, a term's options...) is a
frozen dataclass: each field's annotation is its type and its default the default. A
field may carry more with :func:`option`: a range, the choices, a unit, the key's name in
a file. Its description is the field's entry in the class docstring's ``Attributes``
section (or ``option(doc=...)``). From that one declaration
:func:`laksa_ocp.inputs.schema.read_block` reads a TOML table, and :func:`keys` lists the
keys (name, type, default, range, unit, description) for the documentation of the
problem-file format.

Units: ``unit="time"`` is ``{ value = x, unit = "s" | "tau" }`` stored in dimensionless
``tau``; a physical unit (``"m"``, ``"N"``...) is ``{ value = x, unit = "<unit>" }`` or a
bare number in that unit.
"""

from __future__ import annotations

import dataclasses
import re
import typing
from dataclasses import MISSING, dataclass
from typing import Any

META = "laksa_ocp"


def option(
    default: Any = MISSING,
    *,
    doc: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    choices: tuple | None = None,
    unit: str | None = None,
    key: str | None = None,
    read: bool = True,
    default_factory: Any = MISSING,
) -> Any:
    """A dataclass field with the metadata of its key.

    Parameters
    ----------
    default, default_factory
        As :func:`dataclasses.field`.
    doc
        One line saying what the option does.
    minimum, maximum
        Allowed closed range (``positive``: strictly above ``minimum``).
    choices
        Allowed values.
    unit
        ``"time"`` (seconds or tau, stored in tau) or the SI unit of a number.
    key
        Name of the key in the file when it differs from the field's.
    read
        ``False``: the field is not read from files (set by the code).
    """
    meta = {
        META: {
            "doc": doc,
            "minimum": minimum,
            "maximum": maximum,
            "positive": positive,
            "choices": choices,
            "unit": unit,
            "key": key,
            "read": read,
        }
    }
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclass(frozen=True)
class Key:
    """One key of an option block, as the documentation shows it.

    Attributes
    ----------
    name
        Key in the file.
    kind
        Its type, as written in the declaration (``"int"``, ``"float | None"``...).
    default
        Default value (``None`` when the key is required: see ``required``).
    required
        The key has no default.
    minimum, maximum, positive
        Allowed range.
    choices
        Allowed values, if restricted.
    unit
        Unit of the value (``"time"``: seconds or tau).
    doc
        What the option does.
    """

    name: str
    kind: str
    default: Any
    required: bool
    minimum: float | None
    maximum: float | None
    positive: bool
    choices: tuple | None
    unit: str | None
    doc: str

    def range_text(self) -> str:
        """The allowed range or choices in words (empty when unrestricted)."""
        if self.choices is not None:
            return "one of " + ", ".join(map(str, self.choices))
        if self.minimum is None and self.maximum is None:
            return ""
        lo = "(" if self.positive or self.minimum is None else "["
        a = "-inf" if self.minimum is None else f"{self.minimum:g}"
        b = "inf)" if self.maximum is None else f"{self.maximum:g}]"
        return f"{lo}{a}, {b}"


def _attribute_docs(cls: type) -> dict[str, str]:
    """``{name: first sentence}`` of the ``Attributes`` section of ``cls.__doc__``."""
    doc = cls.__doc__ or ""
    m = re.search(r"\n\s*Attributes\n\s*-+\n(.*?)(\n\s*\n\s*[A-Z][a-z]+\n\s*-+\n|\Z)", doc, re.S)
    if not m:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    text: list[str] = []
    indent = None

    def flush() -> None:
        for n in names:
            out[n] = " ".join(text).strip()

    for line in m.group(1).splitlines():
        if not line.strip():
            continue
        ind = len(line) - len(line.lstrip())
        if indent is None or ind <= indent:
            flush()
            indent = ind
            names, text = [n.strip() for n in line.strip().split(",")], []
        else:
            text.append(line.strip())
    flush()
    return out


def _type_name(tp: Any) -> str:
    if isinstance(tp, type):
        return tp.__name__
    return str(tp).replace("typing.", "").replace("collections.abc.", "")


def fields_of(cls: type) -> list[tuple[dataclasses.Field, Any, dict]]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        meta = dict(f.metadata.get(META, {}))
        if meta.get("read", True):
            out.append((f, hints[f.name], meta))
    return out


def field_default(f: dataclasses.Field) -> Any:
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return MISSING


def keys(cls: type) -> tuple[Key, ...]:
    """The keys of the option block ``cls`` (a dataclass), in declaration order."""
    docs = _attribute_docs(cls)
    out = []
    for f, tp, meta in fields_of(cls):
        d = field_default(f)
        out.append(
            Key(
                name=meta.get("key") or f.name,
                kind=_type_name(tp),
                default=None if d is MISSING else d,
                required=d is MISSING,
                minimum=meta.get("minimum"),
                maximum=meta.get("maximum"),
                positive=bool(meta.get("positive", False)),
                choices=meta.get("choices"),
                unit=meta.get("unit"),
                doc=meta.get("doc") or docs.get(f.name, ""),
            )
        )
    return tuple(out)


def default_of(cls: type, name: str) -> Any:
    """The declared default of field ``name`` of the dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            d = field_default(f)
            if d is MISSING:
                raise KeyError(f"{cls.__name__}.{name} has no default")
            return d
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def _in_range(v: float, meta: dict) -> bool:
    lo, hi, positive = meta.get("minimum"), meta.get("maximum"), meta.get("positive", False)
    ok = v == v  # not nan
    if lo is not None:
        ok = ok and (v > lo if positive else v >= lo)
    if hi is not None:
        ok = ok and v <= hi
    return ok


def check(block: Any) -> None:
    """Check every field of the dataclass instance ``block`` against its declared range
    and choices (for blocks made in code; files are checked as they are read).

    Raises
    ------
    ValueError
        Naming the field, its value and what is allowed.
    """
    for f in dataclasses.fields(block):
        meta = f.metadata.get(META)
        if not meta:
            continue
        v = getattr(block, f.name)
        choices = meta.get("choices")
        if choices is not None and v is not None and v not in choices:
            raise ValueError(f"{f.name} must be one of {', '.join(map(str, choices))}, got {v!r}")
        if meta.get("minimum") is None and meta.get("maximum") is None:
            continue
        values = v if isinstance(v, tuple) else (v,)
        for x in values:
            if x is None or isinstance(x, bool) or not isinstance(x, (int, float)):
                continue
            if not _in_range(float(x), meta):
                k = Key(
                    f.name,
                    "",
                    None,
                    False,
                    meta.get("minimum"),
                    meta.get("maximum"),
                    meta.get("positive", False),
                    None,
                    None,
                    "",
                )
                raise ValueError(f"{f.name} = {x!r} outside the allowed range {k.range_text()}")
