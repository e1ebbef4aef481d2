"""Flight-data CSV: the format ``simulate --csv`` writes and ``identify`` reads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from laksa_ocp.flight_data import FlightData, FlightDataError, noise_sigma, read_flight_csv


def _data() -> FlightData:
    t = np.linspace(0.0, 1.0, 6)
    return FlightData(
        t,
        {"theta": np.sin(t), "tension_B+": 20 + t, "euler_angles[1]": 0.1 * t},
        {"theta": "rad", "tension_B+": "N", "euler_angles[1]": "rad"},
        "test",
    )


def test_csv_round_trip_keeps_values_units_and_missing_samples(tmp_path):
    data = _data()
    data.columns["tension_B+"][2] = np.nan
    path = data.to_csv(tmp_path / "flight.csv")
    header = path.read_text().splitlines()[0]
    assert header == "time [s],theta [rad],tension_B+ [N],euler_angles[1] [rad]"
    assert ",," in path.read_text().splitlines()[3]  # the missing sample is an empty cell
    back = read_flight_csv(path, {"theta": "rad", "tension_B+": "N", "euler_angles": "rad"})
    np.testing.assert_array_equal(back.time, data.time)
    for k in data.names:
        np.testing.assert_array_equal(back[k], data[k])  # repr() of floats is exact
    assert back.units == data.units


def test_degrees_are_converted_to_the_model_unit(tmp_path):
    path = tmp_path / "deg.csv"
    path.write_text("time [s],theta [deg]\n0,90\n0.1,45\n0.2,\n")
    d = read_flight_csv(path, {"theta": "rad"})
    np.testing.assert_allclose(d["theta"][:2], [math.pi / 2, math.pi / 4])
    assert math.isnan(d["theta"][2])
    assert d.units["theta"] == "rad"


@pytest.mark.parametrize(
    ("text", "where"),
    [
        ("t [min],x [m]\n0,1\n1,2\n", "time"),
        ("time [s],x\n0,1\n1,2\n", "column 2"),
        ("time [s],x [m]\n0,1\n0,2\n", "strictly increasing"),
        ("time [s],x [m]\n0,1\n1,abc\n", "'abc' is not a number"),
        ("time [s],x [m],x [m]\n0,1,1\n1,2,2\n", "duplicated"),
        ("time [s],theta [m]\n0,1\n1,2\n", "does not match"),
        ("time [s],x [m]\n0,1\n", "at least two samples"),
    ],
)
def test_malformed_files_name_the_file_and_the_column(tmp_path, text, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(FlightDataError, match=where) as err:
        read_flight_csv(path, {"theta": "rad"})
    assert str(path) in str(err.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(FlightDataError, match="cannot read"):
        read_flight_csv(tmp_path / "none.csv")


def test_noise_specifications():
    v = np.array([10.0, -20.0, 0.0, np.nan])
    np.testing.assert_allclose(noise_sigma(0.5, v, "N", key="f"), 0.5)
    rel = noise_sigma("2%", v, "N", key="f")
    rms = math.sqrt((100 + 400 + 0) / 3)
    # 2 % of |value|, floored at 2 % of a tenth of the RMS; a missing sample gets the RMS
    np.testing.assert_allclose(rel, [0.2, 0.4, 0.02 * 0.1 * rms, 0.02 * rms])
    np.testing.assert_allclose(noise_sigma("0.5 deg", v, "rad", key="a"), math.radians(0.5))
    for bad in ("-1%", "0.5 parsec", "x", 0.0):
        with pytest.raises(ValueError, match="noise of 'f'"):
            noise_sigma(bad, v, "N", key="f")


def test_with_noise_is_reproducible_and_matches_vector_names():
    d = _data()
    a = d.with_noise({"euler_angles": 0.01, "tension_B+": "2%"}, seed=3)
    b = d.with_noise({"euler_angles": 0.01, "tension_B+": "2%"}, seed=3)
    np.testing.assert_array_equal(a["euler_angles[1]"], b["euler_angles[1]"])
    assert not np.array_equal(a["euler_angles[1]"], d["euler_angles[1]"])
    np.testing.assert_array_equal(a["theta"], d["theta"])  # no noise asked for it
    with pytest.raises(KeyError, match="unknown column"):
        d.with_noise({"nothing": 1.0}, seed=0)


def test_from_trajectory_splits_vector_signals():
    from laksa_ocp.results import Trajectory

    tau = np.linspace(0, 1, 4)
    traj = Trajectory(
        tau=tau,
        y=np.zeros((4, 1)),
        state_names=["x"],
        time_scale=2.0,
        signals={"x": tau, "v": np.column_stack([tau, -tau])},
        units={"x": "m", "v": "m/s"},
    )
    d = FlightData.from_trajectory(traj)
    assert d.names == ["x", "v[0]", "v[1]"]
    np.testing.assert_allclose(d.time, 2 * tau)
    assert FlightData.from_trajectory(traj, ["v[1]"]).names == ["v[1]"]
    assert d.window(0.5, 1.5).time.tolist() == pytest.approx([2 / 3, 4 / 3])
