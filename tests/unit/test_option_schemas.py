"""Option blocks declared once: every key read from the declaration, unknown keys
rejected (term options included), types and ranges checked, errors naming file and key,
and the keys introspectable for the documentation."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import laksa_ocp as lk
from laksa_ocp.inputs.schema import block_from_mapping, read_block
from laksa_ocp.inputs.toml import Reader
from laksa_ocp.ocp.spec import Collocation, Homotopy, Horizon, OcpSpec, Refinement, SolverOptions
from laksa_ocp.ocp.terms import TERMS, MeanOutputOptions
from laksa_ocp.options import default_of, keys
from laksa_ocp.periodic import PeriodicSettings
from laksa_ocp.simulate import SimulationOptions

BLOCKS = (Collocation, SolverOptions, Homotopy, Refinement, SimulationOptions, PeriodicSettings)


@pytest.mark.parametrize("cls", BLOCKS + tuple(t.options for t in TERMS.values()))
def test_every_key_is_documented(cls):
    """Name, type, default and a description for each key (what the reference shows)."""
    for k in keys(cls):
        assert k.name and k.kind and k.doc, (cls.__name__, k)


def test_defaults_come_from_the_declaration():
    r = Reader({}, "f.toml", "ocp.collocation")
    c = read_block(Collocation, r)
    assert (
        (c.intervals, c.degree, c.scheme)
        == (40, 3, "radau")
        == (
            default_of(Collocation, "intervals"),
            default_of(Collocation, "degree"),
            default_of(Collocation, "scheme"),
        )
    )
    solver = {k.name: k for k in keys(SolverOptions)}
    assert solver["max_iter"].default == 1000 and solver["tol"].default == 1e-8
    assert solver["ipopt"].kind.startswith("Mapping")  # [ocp.solver.ipopt], field `extra`


@pytest.mark.parametrize(
    ("cls", "table", "key", "words"),
    [
        (Collocation, {"intervals": 0}, "ocp.collocation.intervals", "[1, 5000]"),
        (Collocation, {"degree": 12}, "ocp.collocation.degree", "[1, 9]"),
        (Collocation, {"scheme": "gauss"}, "ocp.collocation.scheme", "radau, legendre"),
        (Collocation, {"intervals": 4.5}, "ocp.collocation.intervals", "expected int"),
        (Collocation, {"intervalz": 4}, "ocp.collocation.intervalz", "unknown key"),
        (Collocation, {"grid": [0.5, 0.5]}, "ocp.collocation.grid", "unknown key"),
        (Refinement, {"split_target": 1.5}, "ocp.collocation.split_target", "(0, 1]"),
        (Homotopy, {"stages": [0.0, 0.5]}, "ocp.collocation.stages", "last homotopy stage"),
        (SolverOptions, {"compile": "yes"}, "ocp.collocation.compile", "expected bool"),
        (SimulationOptions, {"method": "rk4"}, "ocp.collocation.method", "method"),
    ],
)
def test_bad_values_name_file_and_key(cls, table, key, words):
    with pytest.raises(lk.ProblemError) as err:
        read_block(cls, Reader(table, "f.toml", "ocp.collocation"))
    assert err.value.file == "f.toml" and err.value.key == key
    assert words in str(err.value)


def test_time_keys_read_seconds_or_tau():
    r = Reader({"start": {"value": 2.0, "unit": "s"}, "step": {"value": 0.1, "unit": "tau"}}, "f", "p")
    s = read_block(PeriodicSettings, r, time_scale=4.0, period=None)
    assert s.tau0 == pytest.approx(0.5) and s.step == pytest.approx(0.1)


def test_term_options_checked_like_every_block():
    o = block_from_mapping(MeanOutputOptions, {"output": "winch_power", "component": 1})
    assert o.projection is None and o.component == 1
    with pytest.raises(lk.ProblemError, match="unknown key"):
        block_from_mapping(MeanOutputOptions, {"output": "winch_power", "projektion": [1, 0, 0]})
    with pytest.raises(lk.ProblemError, match="missing key"):
        block_from_mapping(MeanOutputOptions, {})


def test_misspelt_term_option_in_a_problem_file(tmp_path):
    """A misspelt term option is rejected as a misspelt section key is."""
    text = Path(lk.load_problem("kite_surf/optimal_steering").file).read_text()
    assert 'term = "mean_output"' in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('term = "mean_output"', 'term = "mean_output"\ncomponant = 1', 1))
    with pytest.raises(lk.ProblemError) as err:
        lk.load_problem(bad)
    assert err.value.file == str(bad) and err.value.key.endswith("componant")


def test_ocp_top_level_scalars_read_from_the_spec():
    ks = {k.name: k for k in keys(OcpSpec)}
    assert set(ks) == {"periodic", "extra_derivatives", "dynamics", "scale_residuals"}
    assert ks["dynamics"].choices == ("implicit", "explicit") and ks["periodic"].default is True
    assert math.isinf(default_of(Horizon, "upper"))
