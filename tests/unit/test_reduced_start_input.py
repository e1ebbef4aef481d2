"""``[ocp.guess] from = "reduced_model"``: its reader and its input errors (the map of a
point-mass optimum to KiteFlex states: ``tests/integration/test_reduced_start.py``)."""

from __future__ import annotations

import math

import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp.reduced_start import ReducedStart

# the AP2 file with a horizon guess: a reduced-model start needs one (no circle gives it)
BASE = (
    'extends = "kite_flex/ap2_pumping"\n[ocp]\nhorizon = { guess = { value = 34.69, unit = "s" }, '
    'lower = { value = 20.0, unit = "s" }, upper = { value = 70.0, unit = "s" } }\n'
)


def _read(tmp_path, guess: str):
    f = tmp_path / "reduced.toml"
    f.write_text(BASE + "[ocp.guess]\n" + guess)
    return lk.load_problem(f)


def test_reduced_start_reads_into_its_setup(tmp_path):
    prob = _read(
        tmp_path, 'from = "reduced_model"\nproblem = "point_mass/ap2_pumping"\nlift_curve = [0.5, 5.0]\n'
    )
    guess = prob.ocp.guess
    assert guess.source == "reduced_model" and guess.circle is None
    assert guess.reduced.problem == "point_mass/ap2_pumping"
    assert guess.reduced.lift_curve == (0.5, 5.0)
    assert guess.reduced.source() == "point_mass/ap2_pumping"  # a bundled name stays a name


def test_a_relative_reduced_path_is_taken_from_the_problem_folder(tmp_path):
    (tmp_path / "pm.toml").write_text('extends = "point_mass/ap2_pumping"\n')
    prob = _read(tmp_path, 'from = "reduced_model"\nproblem = "pm.toml"\n')
    assert prob.ocp.guess.reduced.source() == tmp_path / "pm.toml"
    assert prob.ocp.guess.reduced.lift_curve == (0.0, 2 * math.pi)  # thin-airfoil default


@pytest.mark.parametrize(
    ("guess", "words"),
    [
        ('problem = "point_mass/no_such_problem"', r"reduced\.toml.*ocp\.guess\.problem.*no problem called"),
        ('problem = "missing.toml"', r"ocp\.guess\.problem.*no problem called"),
        (
            'problem = "point_mass/ap2_pumping"\nlift_curve = [0.5]',
            r"ocp\.guess\.lift_curve.*C_L = a \+ b alpha",
        ),
        ('problem = "point_mass/ap2_pumping"\nlift_curve = [0.5, -1.0]', r"ocp\.guess\.lift_curve.*slope"),
        ('problem = "point_mass/ap2_pumping"\nradius = 3', r"ocp\.guess.*radius"),
    ],
)
def test_bad_reduced_start_names_file_and_key(tmp_path, guess, words):
    with pytest.raises(ProblemError, match=words):
        _read(tmp_path, 'from = "reduced_model"\n' + guess + "\n")


def test_the_lift_slope_must_be_positive():
    with pytest.raises(ValueError, match="slope"):
        ReducedStart("point_mass/ap2_pumping", lift_curve=(0.5, 0.0))
