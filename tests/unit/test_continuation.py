"""Pseudo-arclength continuation on small models with known branches: a fold
(``x' = mu - x^2``), a Hopf point (the normal form), a pitchfork (``x' = mu x - x^3``),
controls held in SI while a parameter changes the force scale, a homotopy, and the
table, physical flags and ``[branch]`` reader."""

from __future__ import annotations

import csv
import json
import math

import casadi as ca
import numpy as np
import pytest

from laksa_ocp.branch_path import homotopy_path, parameter_path
from laksa_ocp.branch_results import BranchPanel
from laksa_ocp.continuation import BranchOptions, continue_equilibria
from laksa_ocp.exceptions import ConvergenceError, ParameterError
from laksa_ocp.inputs.branch import read_branch
from laksa_ocp.inputs.toml import Reader
from laksa_ocp.model import Model, Variable
from laksa_ocp.parameters import ParameterSpec
from laksa_ocp.trim import trim

#: interpreted kernels: these models are tiny, compiling them would only cost time
OPTS = BranchOptions(compile=False)


def toy_model(name, rhs, n, *, params=("toy.mu",), time_scale=1.0, force_scale=None, outputs=None):
    """A model ``dy/dtau = rhs(y, u, p)`` with ``n`` states (quantity ``length``), one
    control ``push`` (a force; its dimensionless value is ``push / F``) and scalar
    parameters (unit ``-``, range [-10, 10]). ``force_scale`` names the parameter that
    is the force scale ``F`` (default 1 N). ``outputs``: ``{name: (quantity, fn(y, u, p))}``."""
    t, y, u, p = ca.SX.sym("t"), ca.SX.sym("y", n), ca.SX.sym("u", 1), ca.SX.sym("p", len(params))
    pd = {k: p[i] for i, k in enumerate(params)}
    f = rhs(y, u[0], pd)
    outs = outputs or {"x_out": ("dimensionless", lambda y, u, p: y[0])}
    args = [t, y, u, p]
    F = pd[force_scale] if force_scale else ca.SX(1.0)
    return Model(
        name=name,
        states=tuple(Variable(f"x{i}", "length", f"coordinate {i}") for i in range(n)),
        controls=(Variable("push", "force", "applied force"),),
        parameters=tuple(ParameterSpec(k, "-", k, minimum=-10.0, maximum=10.0) for k in params),
        outputs=tuple(Variable(k, q, k) for k, (q, _) in outs.items()),
        ode=ca.Function("ode", args, [f]),
        implicit=ca.Function("imp", args, [ca.SX.eye(n), f]),
        output_function=ca.Function("out", args, [fn(y, u[0], pd) for _, fn in outs.values()]),
        scales=ca.Function("scales", [p], [ca.SX(1.0), ca.SX(time_scale), F]),
        nominal_controls={"push": 0.0},
        trim_guess=tuple([0.0] * n),
        citation="test model",
    )


def fold_model() -> Model:
    """``x0' = mu - x0^2``, ``x1' = -x1``: the branches ``x0 = +-sqrt(mu)`` meet in a
    fold at ``mu = 0``; ``x0 > 0`` is stable. Outputs: a line tension ``x0`` (compressed
    on the lower branch) and an altitude ``x0 + 0.5``."""
    return toy_model(
        "toy_fold",
        lambda y, u, p: ca.vertcat(p["toy.mu"] - y[0] ** 2, -y[1]),
        2,
        outputs={
            "tension_line": ("force", lambda y, u, p: y[0]),
            "altitude": ("length", lambda y, u, p: y[0] + 0.5),
        },
    )


def hopf_model(omega: float, time_scale: float) -> Model:
    """The Hopf normal form: the origin has eigenvalues ``mu +- i omega``
    (dimensionless), so a Hopf point at ``mu = 0`` of frequency ``omega / T`` rad/s."""

    def rhs(y, u, p):
        r2 = y[0] ** 2 + y[1] ** 2
        mu = p["toy.mu"]
        return ca.vertcat(mu * y[0] - omega * y[1] - y[0] * r2, omega * y[0] + mu * y[1] - y[1] * r2)

    return toy_model("toy_hopf", rhs, 2, time_scale=time_scale)


def branch_of(model, start, stop, y0, origin=None, key="toy.mu", p=(0.0,), u=(0.0,), options=OPTS):
    path = parameter_path(model, key, np.array(p, float), np.array(u, float))
    return continue_equilibria(model, path, start, stop, np.array(y0, float), origin=origin, options=options)


def test_fold_is_located_and_the_branch_turns_back():
    m = fold_model()
    b = branch_of(m, 1.0, -1.0, [1.0, 0.0])
    assert b.status == "turned_back"  # no equilibrium below mu = 0: it returns on x0 < 0
    folds = [f for f in b.bifurcations if f.kind == "fold"]
    assert len(folds) == 1 and folds[0].refined
    # refinement to 1e-12 in arclength: mu is quadratic in it at a fold
    assert abs(folds[0].value) < 1e-10
    assert abs(folds[0].y[0]) < 1e-9
    assert abs(folds[0].eigenvalue) < 1e-9
    # every point solves the equations and sits on its branch
    x0 = b.y[:, 0]
    np.testing.assert_allclose(x0**2, b.values, atol=1e-10)
    assert b.values[-1] == pytest.approx(1.0, abs=1e-14) and x0[-1] == pytest.approx(-1.0, abs=1e-10)
    # stability: x0 > 0 stable (eigenvalue -2 x0)
    regular = np.array(b.kinds) == "regular"
    np.testing.assert_array_equal(b.stable[regular], x0[regular] > 0)


def test_fold_loses_the_solution_beyond_it():
    m = fold_model()
    b = branch_of(m, 1.0, -1.0, [1.0, 0.0])
    fold = next(f for f in b.bifurcations if f.kind == "fold")
    u = np.zeros(1)
    with pytest.raises(ConvergenceError):
        trim(m, np.array([fold.value - 0.01]), u, fold.y)
    before = trim(m, np.array([fold.value + 0.01]), u, fold.y + np.array([0.05, 0.0]))
    assert before.y[0] == pytest.approx(0.1, abs=1e-9)


def test_physical_flags_mark_compression_and_ground():
    m = fold_model()
    b = branch_of(m, 1.0, -1.0, [1.0, 0.0])
    x0 = b.y[:, 0]
    compressed = np.array(["compressive" in s for s in b.issues])
    below = np.array(["below the ground" in s for s in b.issues])
    np.testing.assert_array_equal(compressed, x0 < 0)
    np.testing.assert_array_equal(below, x0 + 0.5 <= 0)
    np.testing.assert_array_equal(b.physical, ~(compressed | below))


@pytest.mark.parametrize("time_scale", [1.0, 2.5])
def test_hopf_point_and_frequency(time_scale):
    omega = 2.0
    m = hopf_model(omega, time_scale)
    b = branch_of(m, -1.0, 1.0, [0.0, 0.0])
    assert b.status == "completed"
    (h,) = b.bifurcations
    assert h.kind == "hopf" and h.refined
    assert abs(h.value) < 1e-10
    assert h.frequency == pytest.approx(omega / time_scale, rel=1e-10)
    assert h.period == pytest.approx(2 * math.pi * time_scale / omega, rel=1e-10)
    # the origin is stable for mu < 0 only
    regular = np.array(b.kinds) == "regular"
    np.testing.assert_array_equal(b.stable[regular], b.values[regular] < 0)
    # eigenvalues in SI are the dimensionless ones over the time scale
    np.testing.assert_allclose(b.eigenvalues_si[:, 0].real, b.values / time_scale, atol=1e-12)


def test_pitchfork_is_a_branch_point_not_a_fold():
    m = toy_model("toy_pitchfork", lambda y, u, p: ca.vertcat(p["toy.mu"] * y[0] - y[0] ** 3), 1)
    b = branch_of(m, -1.0, 1.0, [0.0])
    (bp,) = b.bifurcations
    assert bp.kind == "branch_point" and bp.refined
    assert abs(bp.value) < 1e-10
    assert np.max(np.abs(b.y)) < 1e-12  # stays on the trivial branch


def test_controls_are_held_in_si_when_a_parameter_changes_the_scales():
    # x' = push / F - x with F = toy.force: the equilibrium is x = push_SI / F
    m = toy_model(
        "toy_scaled", lambda y, u, p: ca.vertcat(u - y[0]), 1, params=("toy.force",), force_scale="toy.force"
    )
    b = branch_of(m, 1.0, 4.0, [3.0], key="toy.force", p=(1.0,), u=(3.0,))
    np.testing.assert_allclose(b.y[:, 0], 3.0 / b.values, rtol=1e-12)
    # and a control as the parameter: x = push_SI / F at F = 2
    b = branch_of(m, -2.0, 2.0, [0.0], key="push", origin=0.0, p=(2.0,), u=(0.0,))
    assert b.parameter == "push" and b.unit == "N"
    np.testing.assert_allclose(b.y[:, 0], b.values / 2.0, rtol=1e-12, atol=1e-14)
    assert b.values[0] == -2.0 and b.values[-1] == 2.0  # through the origin to both ends


def test_homotopy_between_two_parameter_sets():
    m = toy_model("toy_affine", lambda y, u, p: ca.vertcat(p["toy.a"] - y[0]), 1, params=("toy.a",))
    path = homotopy_path(m, np.array([1.0]), np.zeros(1), np.array([3.0]), np.zeros(1))
    b = continue_equilibria(m, path, 0.0, 1.0, np.array([1.0]), options=OPTS)
    assert b.parameter == "homotopy"
    np.testing.assert_allclose(b.y[:, 0], 1.0 + 2.0 * b.values, rtol=1e-12)
    assert b.values[-1] == 1.0


def test_no_equilibrium_at_the_origin_raises():
    m = fold_model()
    with pytest.raises(ConvergenceError, match="no equilibrium"):
        branch_of(m, -1.0, -0.5, [0.0, 0.0])


def test_table_csv_and_json(tmp_path):
    m = fold_model()
    b = branch_of(m, 1.0, 0.5, [1.0, 0.0])
    cols = b.columns(n_eigenvalues=2)
    heads = list(cols)
    assert heads[:4] == ["point", "toy.mu [-]", "x0 [m]", "x1 [m]"]
    assert {"tension_line [N]", "altitude [m]", "eig1_re [1/s]", "eig2_im [rad/s]"} <= set(heads)
    assert heads[-3:] == ["stable", "physical", "issues"]
    path = b.to_csv(tmp_path / "b.csv", n_eigenvalues=2)
    with open(path) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == heads and len(rows) == len(b) + 1
    np.testing.assert_allclose([float(r[1]) for r in rows[1:]], b.values, rtol=0, atol=0)
    data = json.loads(b.to_json(tmp_path / "b.json").read_text())
    assert data["parameter"] == {"name": "toy.mu", "unit": "-"}
    assert len(data["eigenvalues"]["re"]) == len(b)
    assert data["columns"]["x0 [m]"] == pytest.approx(b.y[:, 0].tolist(), abs=0)
    files = b.save_plots([BranchPanel("x", ("x0", "tension_line")), *b.default_panels()], tmp_path)
    assert all(f.stat().st_size > 0 for f in files)


def test_options_are_checked():
    with pytest.raises(ValueError, match="max_step"):
        BranchOptions(initial_step=0.1, max_step=0.01)
    with pytest.raises(ValueError, match="detect"):
        BranchOptions(detect=("cusp",))


def _read(table, model=None):
    return read_branch(Reader(table, "f.toml", "branch"), model or fold_model())


def test_branch_reader_values_units_and_errors():
    s = _read(
        {
            "parameter": "toy.mu",
            "start": 1.0,
            "stop": {"value": 0.5, "unit": "-"},
            "options": {"max_step": 0.1},
        }
    )
    assert (s.parameter, s.start, s.stop, s.options.max_step) == ("toy.mu", 1.0, 0.5, 0.1)
    bad = [
        ({"parameter": "toy.nu", "start": 0.0, "stop": 1.0}, "branch.parameter"),
        ({"parameter": "toy.mu", "start": 1.0, "stop": 1.0}, "branch.stop"),
        ({"parameter": "toy.mu", "start": 0.0, "stop": 11.0}, "branch.stop"),
        ({"parameter": "toy.mu", "start": 0.0, "stop": 1.0, "options": {"steps": 3}}, "branch.options.steps"),
        ({"parameter": "toy.mu", "start": 0.0, "stop": 1.0, "outputs": ["lift"]}, "branch.outputs"),
        ({"parameter": "toy.mu", "start": 0.0, "stop": 1.0, "homotopy": {}}, "branch.homotopy"),
        ({"parameter": "homotopy"}, "branch.homotopy"),
        ({"parameter": "toy.mu", "start": 0.0, "stop": 1.0, "colour": "red"}, "branch.colour"),
        (
            {
                "parameter": "toy.mu",
                "start": 0.0,
                "stop": 1.0,
                "abscissa": {"name": "a", "unit": "m", "terms": {"x": 1}},
            },
            "branch.abscissa.terms.x",
        ),
    ]
    for table, key in bad:
        with pytest.raises(ParameterError) as err:
            _read(table)
        assert f"key '{key}'" in str(err.value), (table, str(err.value))
    s = _read({"parameter": "homotopy", "homotopy": {"toy.mu": {"value": 0.5, "unit": "-"}}})
    assert (s.start, s.stop, dict(s.homotopy_parameters)) == (0.0, 1.0, {"toy.mu": 0.5})
