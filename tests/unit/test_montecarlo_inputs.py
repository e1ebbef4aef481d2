"""Monte-Carlo inputs: ``--set-dist`` parsing (errors name the option, the parameter and
what is allowed) and the draws (per run, in the parameter's range)."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.checks import ArgumentError
from laksa_ocp.ocp.montecarlo import MonteCarloSpec, parse_distribution


@pytest.fixture(scope="module")
def specs():
    return {s.name: s for s in lk.load_problem("point_mass/traction_loop").parameters.specs}


def test_normal_and_uniform_are_read_in_the_parameters_unit(specs):
    d = parse_distribution("environment.wind_speed=normal:10,1.5", specs)
    assert (d.kind, d.a, d.b, d.unit) == ("normal", 10.0, 1.5, "m/s")
    u = parse_distribution(" aero.drag_coefficient = uniform:0.03,0.08:- ", specs)
    assert (u.name, u.kind, u.a, u.b) == ("aero.drag_coefficient", "uniform", 0.03, 0.08)


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("environment.wind_speed", ["--set-dist", "NAME=normal:MEAN,STD"]),
        ("aero.nothing=normal:1,2", ["--set-dist aero.nothing", "unknown parameter"]),
        ("environment.wind_speed=gauss:1,2", ["--set-dist environment.wind_speed", "normal:MEAN,STD", "m/s"]),
        ("environment.wind_speed=normal:10", ["--set-dist environment.wind_speed", "two numbers"]),
        ("environment.wind_speed=normal:10,abc", ["--set-dist environment.wind_speed", "two numbers"]),
        ("environment.wind_speed=normal:10,inf", ["--set-dist environment.wind_speed", "finite"]),
        (
            "environment.wind_speed=normal:10,0",
            ["--set-dist environment.wind_speed", "deviation must be > 0"],
        ),
        ("environment.wind_speed=normal:-1,2", ["--set-dist environment.wind_speed", "outside", "[0, inf]"]),
        ("environment.wind_speed=uniform:5,5", ["--set-dist environment.wind_speed", "LOW < HIGH"]),
        ("environment.gust_amplitude=uniform:0.5,1.5", ["environment.gust_amplitude", "[0, 1]"]),
        ("environment.wind_speed=normal:10,1:km/h", ["unit 'km/h'", "'m/s'"]),
    ],
)
def test_bad_distributions_name_the_option_and_what_is_allowed(specs, text, words):
    with pytest.raises(ArgumentError) as err:
        parse_distribution(text, specs)
    for w in words:
        assert w in str(err.value)


def test_each_run_draws_the_same_values_whatever_the_order(specs):
    spec = MonteCarloSpec(
        (
            parse_distribution("environment.wind_speed=normal:1,3", specs),
            parse_distribution("aero.drag_coefficient=uniform:0.03,0.08", specs),
        ),
        runs=50,
        seed=11,
    )
    forward = [spec.draw(i)[0] for i in range(50)]
    assert [spec.draw(i)[0] for i in reversed(range(50))] == forward[::-1]
    assert all(spec.draw(i)[1] == 0.0 for i in range(50))  # no gust phase asked for
    wind = np.array([d["environment.wind_speed"] for d in forward])
    cd = np.array([d["aero.drag_coefficient"] for d in forward])
    # a normal of mean 1, deviation 3 truncated to the range [0, inf): no draw below 0
    assert wind.min() >= 0 and np.unique(wind).size == 50
    assert cd.min() >= 0.03 and cd.max() <= 0.08
    assert MonteCarloSpec(spec.distributions, 50, seed=12).draw(0)[0] != forward[0]
    # the gust phase is drawn after the parameters: they stay the same
    gusty = MonteCarloSpec(spec.distributions, 50, seed=11, gust_phase=True)
    phases = np.array([gusty.draw(i)[1] for i in range(50)])
    assert [gusty.draw(i)[0] for i in range(50)] == forward
    assert phases.min() >= 0 and phases.max() < 2 * np.pi and np.unique(phases).size == 50


@pytest.mark.parametrize(("runs", "seed"), [(0, 0), (True, 0), (2, -1), (2.5, 0)])
def test_runs_and_seed_are_checked(runs, seed):
    with pytest.raises(ArgumentError):
        MonteCarloSpec((), runs, seed)
