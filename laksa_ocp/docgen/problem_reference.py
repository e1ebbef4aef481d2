"""Reference of the problem-file keys and of the models' parameters and build options.

The page is rendered from :class:`KeyDoc` entries, whatever produces them. Two sources:

* :func:`keys_from_readers` records every key the readers ask for while they load the
  bundled problems (type, default, allowed values or range, unit of ``{ value, unit }``
  pairs), and every option block (a dataclass of :mod:`laksa_ocp.options`) they read
  through :func:`laksa_ocp.inputs.schema.read_fields`. The keys of such a block are then
  written from its schema (:func:`laksa_ocp.options.keys`: type, default, range or
  choices, unit and meaning), all of them, whether a bundled problem sets them or not.
  Keys read one by one (outside a block) are documented on the paths the bundled
  problems take; a branch no bundled problem takes is missing.
* :func:`parameter_keys` and :func:`option_keys` read the models' parameter schemas
  (:class:`~laksa_ocp.parameters.ParameterSpec`) and build-option dataclasses directly.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

from .. import options as option_schema
from ..inputs import schema as schema_reader
from ..inputs import toml as toml_reader
from ..inputs.toml import Reader


@dataclass
class KeyDoc:
    """One documented key.

    Attributes
    ----------
    key
        Dotted key; ``[]`` stands for any entry of an array of tables.
    kind
        Accepted TOML types (``"float"``, ``"str"``, ``"{ value, unit }"``...).
    default
        Value used when the key is absent (empty: required).
    allowed
        Allowed values or range.
    unit
        Unit(s) accepted.
    description
        What it is.
    """

    key: str
    kind: str = ""
    default: str = ""
    allowed: str = ""
    unit: str = ""
    description: str = ""


@dataclass
class _Record:
    kinds: set[str] = field(default_factory=set)
    defaults: set[str] = field(default_factory=set)
    required: bool = False
    choices: tuple = ()
    minimum: float = -math.inf
    positive: bool = False
    units: tuple[str, ...] = ()
    table: bool = False


_INDEX = re.compile(r"\[\d+\]")


def _norm(key: str) -> str:
    return _INDEX.sub("[]", key)


def _type_names(kind: Any) -> set[str]:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    names = {"int": "int", "float": "float", "str": "str", "bool": "bool", "list": "array", "dict": "table"}
    return {names.get(k.__name__, k.__name__) for k in kinds}


@contextmanager
def _recording(records: dict[str, _Record], blocks: dict[str, type] | None = None) -> Iterator[None]:
    """Record every key read through :class:`~laksa_ocp.inputs.toml.Reader` and the
    ``{ value, unit }`` helpers while the block runs, and in ``blocks`` the option-block
    class read at each table (``{table key: dataclass}``)."""
    get, number = Reader.get, Reader.number
    time_value, si_value = toml_reader.time_value, toml_reader.si_value
    read_fields = schema_reader.read_fields

    def read_fields_(cls, r, **kw):
        if blocks is not None:
            blocks[_norm(r.prefix)] = cls
        return read_fields(cls, r, **kw)

    def rec(r: Reader, k: str) -> _Record:
        return records.setdefault(_norm(r.key(k)), _Record())

    def get_(self, k, kind, default=..., *, choices=None):
        entry = rec(self, k)
        entry.kinds |= _type_names(kind)
        entry.table = entry.kinds == {"table"}
        if default is ...:
            entry.required = True
        elif not isinstance(default, dict):
            entry.defaults.add(repr(default))
        if choices is not None:
            entry.choices = tuple(choices)
        return get(self, k, kind, default, choices=choices)

    def number_(self, k, default=..., *, minimum=-math.inf, positive=False):
        entry = rec(self, k)
        entry.minimum, entry.positive = minimum, positive
        return number(self, k, default, minimum=minimum, positive=positive)

    def pair(r: Reader, k: str, units: tuple[str, ...], default: Any) -> None:
        entry = rec(r, k)
        entry.kinds.add("{ value, unit }")
        entry.units = units
        if default is ...:
            entry.required = True
        else:
            entry.defaults.add(repr(default))

    def time_value_(r, k, time_scale, default=..., *, positive=False):
        pair(r, k, toml_reader.TIME_UNITS, default)
        return time_value(r, k, time_scale, default, positive=positive)

    def si_value_(r, k, units, default=...):
        pair(r, k, tuple(units), default)
        return si_value(r, k, units, default)

    swaps = [
        (Reader, "get", get, get_),
        (Reader, "number", number, number_),
        (schema_reader, "read_fields", read_fields, read_fields_),
    ]
    for mod in list(sys.modules.values()):
        if getattr(mod, "__name__", "").startswith("laksa_ocp"):
            for name, old, new in (
                ("time_value", time_value, time_value_),
                ("si_value", si_value, si_value_),
            ):
                if getattr(mod, name, None) is old:
                    swaps.append((mod, name, old, new))
    for owner, name, _, new in swaps:
        setattr(owner, name, new)
    try:
        yield
    finally:
        for owner, name, old, _ in swaps:
            setattr(owner, name, old)


def _record_to_doc(key: str, r: _Record, names: set[str]) -> KeyDoc:
    allowed = ""
    if r.choices and names and len(r.choices) > 3 and set(map(str, r.choices)) <= names:
        allowed = "a name of the model's variables (see its model card)"
    elif r.choices:
        allowed = ", ".join(f"`{c}`" for c in r.choices)
    elif r.minimum > -math.inf:
        allowed = f"{'>' if r.positive else '>='} {r.minimum:g}"
    defaults = sorted(r.defaults)
    default = "required" if r.required and not defaults else " or ".join(f"`{d}`" for d in defaults)
    kinds = sorted(r.kinds - {"int"} if "float" in r.kinds else r.kinds)
    return KeyDoc(
        key=key,
        kind=" or ".join(kinds),
        default=default,
        allowed=allowed,
        unit=", ".join(f"`{u}`" for u in r.units),
    )


def _fold_pairs(records: dict[str, _Record]) -> None:
    """Entries read as a ``{ value, unit }`` table by hand: one record for the pair."""
    children: dict[str, set[str]] = {}
    for key in records:
        if "." in key:
            parent, leaf = key.rsplit(".", 1)
            children.setdefault(parent, set()).add(leaf)
    for parent, leaves in children.items():
        if leaves == {"value", "unit"} and parent in records:
            rec = records[parent]
            rec.kinds = (rec.kinds - {"table"}) | {"{ value, unit }"}
            rec.table = False
            rec.units = tuple(records[f"{parent}.unit"].choices) or rec.units
            del records[f"{parent}.value"], records[f"{parent}.unit"]


def _generalise(records: dict[str, _Record], names: set[str]) -> dict[str, _Record]:
    """Key segments that are variable names of a model become ``<name>``; records that
    then coincide are merged."""
    out: dict[str, _Record] = {}
    for key, r in records.items():
        parts = key.split(".")
        generic = ".".join("<name>" if (i > 0 and p in names) else p for i, p in enumerate(parts))
        if generic in out:
            merged = out[generic]
            merged.kinds |= r.kinds
            merged.defaults |= r.defaults
            merged.required = merged.required and r.required
            merged.units = tuple(dict.fromkeys(merged.units + r.units))
        else:
            out[generic] = r
    return out


def keys_from_readers(load: Callable[[str], Any], names: Iterable[str]) -> list[KeyDoc]:
    """Keys the readers ask for while ``load(name)`` reads each problem in ``names``.

    Tables read only as tables are left out; ``{ value, unit }`` pairs are one row; a key
    segment that is a variable name of the loaded model (a control in
    ``[control.values]``, say) is written ``<name>``.
    """
    records: dict[str, _Record] = {}
    blocks: dict[str, type] = {}
    variables: set[str] = set()
    with _recording(records, blocks):
        for name in names:
            loaded = load(name)
            model = getattr(loaded, "model", None)
            if model is not None:
                variables |= set(model.state_names) | set(model.control_names) | set(model.output_names)
    _fold_pairs(records)
    pairs = {k for k, r in records.items() if "{ value, unit }" in r.kinds}
    records = {k: r for k, r in records.items() if k.rsplit(".", 1)[0] not in pairs or k in pairs}
    records = _generalise(records, variables)
    docs = {
        key: _record_to_doc(key, records[key], variables)
        for key in records
        if not (records[key].table and not records[key].units)
    }
    for prefix, cls in blocks.items():
        for doc in block_keys(cls, prefix):
            docs[doc.key] = doc
    return [docs[key] for key in sorted(docs)]


def _unit_text(unit: str | None) -> str:
    if unit is None:
        return ""
    if unit == "time":
        return ", ".join(f"`{u}`" for u in toml_reader.TIME_UNITS)
    return f"`{unit}`"


def block_keys(cls: type, prefix: str = "") -> list[KeyDoc]:
    """Every key of the option block ``cls`` from its schema, under the table ``prefix``."""
    out = []
    for k in option_schema.keys(cls):
        kind = k.kind + (" or { value, unit }" if k.unit is not None else "")
        out.append(
            KeyDoc(
                key=f"{prefix}.{k.name}" if prefix else k.name,
                kind=kind,
                default="required" if k.required else f"`{k.default!r}`",
                allowed=k.range_text(),
                unit=_unit_text(k.unit),
                description=k.doc,
            )
        )
    return out


def parameter_keys(model) -> list[KeyDoc]:
    """The parameter-file keys of a built model, from its parameter schema."""
    out = []
    for s in model.parameters:
        lo = "(" if s.positive else "["
        rng = (
            "" if (s.minimum == -math.inf and s.maximum == math.inf) else f"{lo}{s.minimum:g}, {s.maximum:g}]"
        )
        out.append(KeyDoc(s.name, "{ value, unit }", "required", rng, f"`{s.unit}`", s.description))
    return out


def option_keys(options_class: type) -> list[KeyDoc]:
    """Build options of a model (the ``[model] options`` table), from its dataclass."""
    out = []
    for f in dataclasses.fields(options_class):
        default = f.default if f.default is not dataclasses.MISSING else None
        out.append(KeyDoc(f.name, str(f.type), f"`{default!r}`"))
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def key_table(docs: Iterable[KeyDoc], *, with_description: bool = True) -> list[str]:
    """Markdown table rows (header included) of ``docs``."""
    head = "| key | type | default | allowed | unit |"
    sep = "|---|---|---|---|---|"
    if with_description:
        head += " meaning |"
        sep += "---|"
    rows = [head, sep]
    for d in docs:
        cells = [f"`{d.key}`", d.kind, d.default, d.allowed, d.unit] + (
            [d.description] if with_description else []
        )
        rows.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return rows


def problem_file_reference(docs: list[KeyDoc], sections_text: str = "") -> str:
    """Markdown page of the problem-file keys, one table per top-level section."""
    lines = [
        "# Problem-file reference",
        "",
        "Every key the problem readers accept, generated from the code",
        "(`laksa_ocp.docgen.problem_reference`): its type, its default (or *required*), the",
        "allowed values or range, the accepted units of `{ value = ..., unit = ... }` entries",
        "and, for the option blocks (`[simulation]`, `[ocp.solver]`, `[branch.options]`...),",
        "its meaning, all from the block's schema. Unknown keys are errors that name the file",
        "and the key. `[]` stands for any entry of an array of tables, `<name>` for a name of",
        "the model's variables. A key read one by one on a path that no bundled problem takes",
        "(another law's option, say) is not listed; the readers' docstrings describe those.",
        "",
    ]
    if sections_text:
        lines += ["```text", sections_text.strip("\n"), "```", ""]
    groups: dict[str, list[KeyDoc]] = {}
    for d in docs:
        head = d.key.split(".", 1)[0].split("[", 1)[0]
        groups.setdefault(head, []).append(d)
    for head, items in groups.items():
        lines += [f"## `[{head}]`" if "." in items[0].key else f"## `{head}`", ""]
        lines += key_table(items, with_description=any(d.description for d in items))
        lines.append("")
    return "\n".join(lines)
