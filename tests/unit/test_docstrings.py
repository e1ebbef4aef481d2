"""Shared docstring descriptions (laksa_ocp.docstrings)."""

import importlib
import inspect
import pkgutil
import re

import pytest

import laksa_ocp
from laksa_ocp.docstrings import fill

PLACEHOLDER = re.compile(r"^\s*%\(\w+\)s\s*$", re.MULTILINE)


def test_a_placeholder_line_becomes_the_shared_description_at_its_indentation():
    @fill
    def f(system, options=None):
        """Integrate.

        Parameters
        ----------
        %(closed_loop_system)s
        %(integration_options)s
        """

    doc = inspect.cleandoc(f.__doc__)
    assert doc.splitlines()[2:] == [
        "Parameters",
        "----------",
        "system",
        "    Closed-loop system.",
        "options",
        "    Integration settings.",
    ]


def test_an_unknown_description_fails_when_the_function_is_defined():
    with pytest.raises(KeyError, match="no_such_text"):

        @fill
        def f():
            """%(no_such_text)s"""


def test_no_docstring_of_the_package_keeps_a_placeholder():
    """Every module whose source writes a placeholder line: none is left in the
    docstrings of what it defines (a missing ``@fill`` would leave one)."""
    checked = 0
    for info in pkgutil.walk_packages(laksa_ocp.__path__, "laksa_ocp."):
        spec = importlib.util.find_spec(info.name)
        if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
            continue
        with open(spec.origin, encoding="utf-8") as fh:
            if not PLACEHOLDER.search(fh.read()):
                continue
        module = importlib.import_module(info.name)
        if module.__name__ == "laksa_ocp.docstrings":
            continue  # its own docstring shows the syntax
        for name, obj in vars(module).items():
            if getattr(obj, "__module__", None) != module.__name__:
                continue
            docs = [obj.__doc__ or ""]
            if inspect.isclass(obj):
                docs += [m.__doc__ or "" for m in vars(obj).values() if callable(m)]
            for doc in docs:
                assert not PLACEHOLDER.search(doc), f"{module.__name__}.{name}"
            checked += 1
    assert checked > 0
