"""Equilibria over a parameter grid: the grid's points, failed trims kept as rows, the
CSV, and a 2-worker Dask LocalCluster giving the serial numbers (each point is trimmed
from the model's guess with the same code, so the rows are equal to the last digit)."""

from __future__ import annotations

import csv
import math

import pytest

import laksa_ocp as lk
from laksa_ocp.checks import ArgumentError
from laksa_ocp.cli import main
from laksa_ocp.equilibrium_grid import equilibrium_grid, grid_axis, grid_points
from laksa_ocp.parallel import dask_available

PROBLEM = "kite_surf/pull_up"
WIND = "environment.wind_speed"
LENGTH = "lines.leading_length"
AXES = {WIND: [6.0, 12.0], LENGTH: [20.0, 25.0]}


def test_grid_axes_and_points():
    assert grid_axis(f"{WIND}=6:12:3") == (WIND, [6.0, 9.0, 12.0])
    assert grid_axis(f"{WIND}=8,6") == (WIND, [8.0, 6.0])
    for bad in (f"{WIND}", f"{WIND}=6:12", f"{WIND}=6:12:1", f"{WIND}=a,b", f"{WIND}=nan"):
        with pytest.raises(ArgumentError, match="--grid"):
            grid_axis(bad)
    points = grid_points({"a": [1.0, 2.0], "b": [3.0, 4.0, 5.0]})
    assert len(points) == 6 and points[0] == {"a": 1.0, "b": 3.0} and points[1] == {"a": 1.0, "b": 4.0}
    with pytest.raises(ArgumentError, match="unknown parameter"):
        equilibrium_grid(PROBLEM, {"environment.no_such_thing": [1.0]})


@pytest.fixture(scope="module")
def serial():
    return equilibrium_grid(PROBLEM, AXES)


def test_each_point_is_the_problems_equilibrium_there(serial):
    """A grid point is the problem's own equilibrium at those parameters: its largest
    real part and stable flag are those of ``Problem.equilibrium``."""
    assert [pt.parameters for pt in serial.points] == grid_points(AXES)
    pt = serial.points[0]
    prob = lk.load_problem(PROBLEM)
    prob.parameters = prob.parameters.replace(pt.parameters)
    eq = prob.equilibrium()
    assert pt.converged and pt.stable == eq.stable
    assert pt.max_real == pytest.approx(max(eq.eigenvalues.real), rel=1e-12)
    assert pt.outputs["altitude"] == pytest.approx(float(eq.outputs["altitude"]), rel=1e-12)


@pytest.mark.skipif(not dask_available(), reason='needs Dask: pip install -e ".[distributed]"')
def test_two_workers_give_the_serial_rows(serial):
    parallel = equilibrium_grid(PROBLEM, AXES, workers=2)
    assert parallel.workers == 2
    assert parallel.csv_text() == serial.csv_text()


def test_cli_writes_the_grid(tmp_path):
    out = tmp_path / "grid.csv"
    args = ["equilibria", PROBLEM, "--grid", f"{WIND}=6,12", "--set", f"{LENGTH}=20", "--out", str(out)]
    assert main(args) == 0
    with out.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [float(r[WIND]) for r in rows] == [6.0, 12.0]
    for r in rows:
        assert r["converged"] in ("0", "1") and r["stable"] in ("0", "1")
        if r["converged"] == "1":
            lam = float(r["max_real_eigenvalue"])
            assert math.isfinite(lam) and (r["stable"] == "1") == (lam < 0)
        else:
            assert r["message"]
