"""The generated reference pages follow the code: every subcommand and option of the
parser, every key the bundled problem files use, every parameter of every model."""

from __future__ import annotations

import argparse
import re

import pytest
import tomllib

from laksa_ocp.cli import build_parser
from laksa_ocp.docgen.cli_reference import cli_reference
from laksa_ocp.docgen.problem_reference import keys_from_readers, parameter_keys, problem_file_reference
from laksa_ocp.problems import load_problem
from laksa_ocp.registry import MODELS, build_model
from laksa_ocp.resources import bundled_problems, data_dir


def test_cli_reference_lists_every_subcommand_and_option():
    parser = build_parser()
    page = cli_reference(parser)
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert len(sub.choices) >= 9
    for name, p in sub.choices.items():
        section = page.split(f"## `laksa-ocp {name}`", 1)[1].split("\n## ", 1)[0]
        for action in p._actions:
            for opt in action.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"`{opt}`" in section, (name, opt)


@pytest.fixture(scope="module")
def problem_keys():
    return keys_from_readers(load_problem, bundled_problems())


#: tables whose keys are free (text, reference numbers) or documented elsewhere
#: (parameter overrides: the model's parameter schema; build options: the model page;
#: ``[ocp.solver.ipopt]``: IPOPT's own options by IPOPT's names, the table documented)
FREE = ("about", "expected", "ocp.expected", "model.set", "model.options", "ocp.solver.ipopt.")


def _file_keys(data, prefix=""):
    """Dotted keys of a TOML document (array entries as ``[]``), leaves only."""
    for k, v in data.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            if set(v) <= {"value", "unit", "source"} and "value" in v:
                yield key
            else:
                yield from _file_keys(v, key)
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            for e in v:
                yield from _file_keys(e, key + "[]")
        else:
            yield key


def test_problem_reference_has_every_key_the_bundled_problems_use(problem_keys):
    documented = [d.key for d in problem_keys]
    patterns = [
        re.compile("^" + re.escape(k).replace(re.escape("<name>"), r"[^.]+") + "$") for k in documented
    ]
    root = data_dir("problems")
    missing = set()
    for file in root.rglob("*.toml"):
        data = tomllib.loads(file.read_text())
        for key in _file_keys(data):
            if key == "extends" or key.startswith(FREE):
                continue
            if key.startswith("ocp.objective[]."):  # term options go to the term's factory
                continue
            if not any(p.match(key) for p in patterns):
                missing.add(key)
    assert not missing, sorted(missing)
    page = problem_file_reference(problem_keys)
    for d in problem_keys:
        assert f"`{d.key}`" in page


def test_problem_reference_records_defaults_and_choices(problem_keys):
    by_key = {d.key: d for d in problem_keys}
    law = by_key["control.law"]
    assert "open_loop" in law.allowed and law.default == "required"
    sense = by_key["ocp.objective[].sense"]
    assert sense.default == "`'min'`" and "max" in sense.allowed
    end = by_key["simulation.end"]
    assert "{ value, unit }" in end.kind and "`tau`" in end.unit and "`s`" in end.unit


def test_option_blocks_are_documented_from_their_schema(problem_keys):
    """Every key of an option block read by the bundled problems is listed from the
    block's schema (with its meaning and range), set in a file or not."""
    from laksa_ocp import options
    from laksa_ocp.continuation import BranchOptions
    from laksa_ocp.ocp.spec import SolverOptions
    from laksa_ocp.simulate import SimulationOptions

    by_key = {d.key: d for d in problem_keys}
    for prefix, cls in (
        ("ocp.solver", SolverOptions),
        ("simulation", SimulationOptions),
        ("branch.options", BranchOptions),
    ):
        for k in options.keys(cls):
            doc = by_key[f"{prefix}.{k.name}"]
            assert doc.description == k.doc and doc.allowed == k.range_text(), doc
    assert by_key["ocp.solver.max_iter"].allowed == "[1, inf)"
    assert by_key["ocp.solver.print_level"].allowed == "[0, 12]"


@pytest.mark.parametrize("name", sorted(MODELS))
def test_parameter_reference_covers_the_schema(name):
    model = build_model(name)
    docs = parameter_keys(model)
    assert [d.key for d in docs] == model.parameter_names
    for d, spec in zip(docs, model.parameters, strict=True):
        assert spec.unit in d.unit and d.description == spec.description
