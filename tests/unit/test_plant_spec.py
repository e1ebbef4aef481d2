"""The plant of a flight (PlantSpec): parameters replaced then scaled by name, the fields
given as a record or as keywords."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from laksa_ocp.ocp.flight import FlightOptions, PlantSpec, plant_spec
from laksa_ocp.ocp.mpc_flight import plant_parameters

# an orbit needs only its model's parameter names and its parameter vector here
ORBIT = SimpleNamespace(
    model=SimpleNamespace(name="toy", parameter_names=["a", "b", "c"]),
    p=np.array([1.0, 2.0, 3.0]),
    period=4.0,
)


def test_parameters_are_replaced_then_scaled_by_name():
    spec = PlantSpec(parameters={"b": 5.0}, parameter_factors={"b": 1.5, "c": 2.0})
    assert spec.parameter_vector(ORBIT).tolist() == [1.0, 7.5, 6.0]
    assert ORBIT.p.tolist() == [1.0, 2.0, 3.0]  # the orbit's own vector is left alone
    assert plant_parameters(ORBIT, {"b": 5.0}, {"b": 1.5, "c": 2.0}).tolist() == [1.0, 7.5, 6.0]


@pytest.mark.parametrize("table", ["parameters", "parameter_factors"])
def test_an_unknown_parameter_is_named(table):
    with pytest.raises(KeyError, match="model 'toy' has no parameter 'd'"):
        PlantSpec(**{table: {"d": 1.0}}).parameter_vector(ORBIT)


def test_keywords_replace_the_fields_of_the_record():
    base = PlantSpec(wind="shear_gust", end=3.0, options=FlightOptions(rtol=1e-7))
    spec = plant_spec(base, {"end": 2.0, "x0": [0.1, 0.2]})
    assert (spec.wind, spec.end, spec.options) == ("shear_gust", 2.0, base.options)
    assert spec.start(ORBIT).tolist() == [0.1, 0.2]
    assert spec.end_time(ORBIT, periods=10) == 2.0
    assert plant_spec(None, {}).end_time(ORBIT, periods=2.5) == 10.0
    assert plant_spec(None, {"wind": "uniform"}) == PlantSpec(wind="uniform")
    with pytest.raises(TypeError, match="windd"):
        plant_spec(None, {"windd": "uniform"})


def test_perturbation_lists_what_differs():
    model = SimpleNamespace(options={"wind": "shear_gust"})
    spec = PlantSpec(parameters={"a": 2.0}, parameter_factors={"b": 1.1})
    assert spec.perturbation(model, "tvlqr") == {
        "wind": "shear_gust",
        "a": 2.0,
        "b x": 1.1,
        "feedback": "tvlqr",
    }
