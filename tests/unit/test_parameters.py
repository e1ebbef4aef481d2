"""Parameter files: every kind of bad input raises one clear ParameterError naming the
file, the key and the allowed range."""

from __future__ import annotations

from pathlib import Path

import pytest

import laksa_ocp as lk
from laksa_ocp.resources import model_file

SCHEMA = lk.build_model("kite_surf").parameters
DEFAULT = model_file("kite_surf").read_text()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "params.toml"
    path.write_text(text)
    return path


def test_default_file_loads_with_sources():
    ps = lk.load_parameters(model_file("kite_surf"), SCHEMA)
    assert ps["kite.mass"] == 3.4
    assert ps["aero.stall_angle"] == pytest.approx(0.4363323129985824)  # given in deg
    assert "Table 1" in ps.sources["kite.mass"]
    assert len(ps.vector()) == len(SCHEMA)


def test_missing_key(tmp_path):
    path = write(tmp_path, DEFAULT.replace('mass = { value = 3.4, unit = "kg", source = "Table 1" }\n', ""))
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    msg = str(err.value)
    assert str(path) in msg and "kite.mass" in msg and "missing" in msg
    assert err.value.key == "kite.mass" and err.value.file == str(path)


def test_unknown_key(tmp_path):
    path = write(tmp_path, DEFAULT.replace("[kite]\n", '[kite]\nwingspan = { value = 4.0, unit = "m" }\n'))
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    assert "kite.wingspan" in str(err.value) and "unknown" in str(err.value)
    assert "kite.span" in str(err.value)  # the allowed names are listed


def test_negative_length(tmp_path):
    path = write(
        tmp_path, DEFAULT.replace("leading_length = { value = 23.85", "leading_length = { value = -23.85")
    )
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    msg = str(err.value)
    assert "lines.leading_length" in msg and "(0, inf]" in msg and "-23.85" in msg


def test_wrong_type(tmp_path):
    path = write(tmp_path, DEFAULT.replace("mass = { value = 3.4", 'mass = { value = "heavy"'))
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    assert "kite.mass" in str(err.value) and "real number" in str(err.value)


def test_wrong_unit(tmp_path):
    path = write(
        tmp_path, DEFAULT.replace('mass = { value = 3.4, unit = "kg"', 'mass = { value = 3.4, unit = "lb"')
    )
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    assert "kite.mass" in str(err.value) and "'lb'" in str(err.value) and "kg" in str(err.value)


def test_not_toml(tmp_path):
    path = write(tmp_path, "this is = = not toml [[[")
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(path, SCHEMA)
    assert str(path) in str(err.value) and "TOML" in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(lk.ParameterError) as err:
        lk.load_parameters(tmp_path / "nope.toml", SCHEMA)
    assert "nope.toml" in str(err.value)


def test_replace_validates():
    ps = lk.load_parameters(model_file("kite_surf"), SCHEMA)
    assert ps.replace({"environment.wind_speed": 9.0})["environment.wind_speed"] == 9.0
    with pytest.raises(lk.ParameterError, match="environment.gust_amplitude"):
        ps.replace({"environment.gust_amplitude": 2.0})  # allowed [0, 1]
    with pytest.raises(lk.ParameterError, match="unknown"):
        ps.replace({"kite.colour": 1.0})


def test_problem_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[model]\nname = "kite_surf"\n[control]\nlaw = "warp_drive"\n')
    with pytest.raises(lk.ProblemError) as err:
        lk.load_problem(bad)
    assert "control.law" in str(err.value) and "open_loop" in str(err.value) and str(bad) in str(err.value)
    bad.write_text('[model]\nname = "kite_surf"\n[simulation]\nend = { value = -1, unit = "s" }\n')
    with pytest.raises(lk.ProblemError, match=r"simulation\.end\.value"):
        lk.load_problem(bad)
    bad.write_text('[model]\nname = "kite_surf"\nset = { "kite.mass" = { value = 0.0, unit = "kg" } }\n')
    with pytest.raises(lk.ParameterError, match="kite.mass"):
        lk.load_problem(bad)
    bad.write_text('[modle]\nname = "kite_surf"\n')
    with pytest.raises(lk.ProblemError, match="unknown section"):
        lk.load_problem(bad)
    with pytest.raises(lk.ProblemError, match="no problem or model"):
        lk.load_problem("kite_surf/no_such_problem")
