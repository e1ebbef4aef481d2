"""Parameter descriptions shared by the docstrings of several public functions.

A docstring names a shared description by a line of its own, ``%(name)s``, where the
description belongs; :func:`fill` (a decorator) replaces that line by the description of
:data:`SHARED`, indented as the line was. The text is written once here, so the
functions that take the same argument describe it alike; the documentation shows the
filled docstrings, and a name that is not in :data:`SHARED` fails at import.

Example::

    @fill
    def f(system, options=None):
        \"\"\"Integrate ``system``.

        Parameters
        ----------
        %(closed_loop_system)s
        %(integration_options)s
        \"\"\"
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Callable
from typing import TypeVar

F = TypeVar("F", bound=Callable)

_BUILD_OPTIONS = """\
options
    Build options; keyword arguments override its fields."""

#: shared descriptions, by name: NumPy-style entries (or sections) at zero indentation
SHARED: dict[str, str] = {
    "build_options": _BUILD_OPTIONS,
    # the whole Parameters section of a model factory whose one argument is its options
    "factory_parameters": "Parameters\n----------\n" + _BUILD_OPTIONS,
    "closed_loop_system": """\
system
    Closed-loop system.""",
    "integration_options": """\
options
    Integration settings.""",
}

_PLACEHOLDER = re.compile(r"^(?P<indent>[ \t]*)%\((?P<name>\w+)\)s[ \t]*$", re.MULTILINE)


def fill(obj: F) -> F:
    """Replace each ``%(name)s`` line of ``obj.__doc__`` by ``SHARED[name]``.

    Raises
    ------
    KeyError
        If a placeholder names no shared description.
    """
    doc = obj.__doc__
    if doc:
        obj.__doc__ = _PLACEHOLDER.sub(_substitute, doc)
    return obj


def _substitute(match: re.Match) -> str:
    name = match["name"]
    if name not in SHARED:
        raise KeyError(f"no shared docstring description {name!r} (known: {', '.join(sorted(SHARED))})")
    indent = match["indent"]
    lines = textwrap.dedent(SHARED[name]).strip().splitlines()
    return "\n".join(indent + line if line else line for line in lines)
