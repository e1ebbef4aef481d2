"""Bundled optimal-control problems solved from their cold starts.

Each solve must converge with MUMPS, satisfy every declared bound at the collocation
points, close its period, and agree with a CVODES re-integration interval by interval
(the discretisation check; an unstable orbit cannot be flown open loop over a whole
period without feedback, so that figure is asserted only for open-loop stable orbits).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp import load_solution
from tests.conftest import assert_ocp_bounds_hold


@pytest.fixture(scope="module")
def steering():
    prob = lk.load_problem("kite_surf/optimal_steering")
    return prob, prob.solve()


def test_optimal_steering_converges_and_respects_bounds(steering):
    prob, sol = steering
    assert sol.success, sol.summary()
    # interval-wise re-integration: 20 cubic Radau intervals over 19.6 s resolve the
    # motion to 1e-4 of each quantity's scale (measured 7.8e-5). Flown open loop over the
    # whole period the mismatch is O(1): the orbit is unstable (lateral mode), so it is
    # reported, not asserted here
    assert sol.interval_error < 1e-4, sol.summary()
    assert_ocp_bounds_hold(prob, sol)


def test_optimal_steering_is_periodic_and_beats_its_cold_start(steering):
    prob, sol = steering
    X0, XN = sol.nodes.X[0, :, 0], sol.nodes.XN
    assert np.max(np.abs(X0 - XN)) < 1e-8
    # the waypoint: the sweep reaches the mirror azimuth at half period
    i_half = sol.nodes.X.shape[0] // 2
    assert sol.nodes.X[i_half, 0, 0] <= -0.2327 + 1e-8
    # cold start: LAKSA's PID steering orbit, mean downwind pull ~48.5 N at u_p = 0.5;
    # the optimum flies near full power (u_p ~ 0.88) at the stall limit of alpha
    assert sol.objective > 2.0 * 48.5
    alpha = np.degrees(sol.trajectory.signals["alpha"])
    assert alpha.max() == pytest.approx(25.0, abs=1e-4)
    expected = prob.ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])


def test_solution_saves_and_loads(steering, tmp_path):
    _, sol = steering
    folder = sol.save(tmp_path / "sol")
    back = load_solution(folder)
    assert back.problem == "kite_surf/optimal_steering"
    np.testing.assert_array_equal(back.nodes.X, sol.nodes.X)
    np.testing.assert_array_equal(back.nodes.V, sol.nodes.V)
    assert back.summary["objective"] == pytest.approx(sol.objective, rel=1e-15)
    assert back.grid["degree"] == 3 and len(back.grid["fractions"]) == 20
    np.testing.assert_allclose(back.trajectory.signals["bar_angle"], sol.trajectory.signals["bar_angle"])


def test_cli_optimize_writes_solution(tmp_path, capsys):
    args = ["optimize", "kite_surf/optimal_steering", "--intervals", "12", "--out", str(tmp_path)]
    rc = main([*args, "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "converged" in out and "homotopy s = 0" in out
    assert (tmp_path / "nodes.npz").exists() and (tmp_path / "summary.json").exists()


def test_cli_optimize_refines_the_grid(tmp_path, capsys):
    args = ["optimize", "kite_surf/optimal_steering", "--intervals", "12", "--refine", "2"]
    rc = main([*args, "--out", str(tmp_path), "--no-plots"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "then up to 2 mesh refinement passes" in out and "grid refined 12 -> " in out
    saved = load_solution(tmp_path)
    passes = saved.summary["stats"]["refinement"]["passes"]
    assert passes[0]["intervals"] == 12 and 1 < len(passes) <= 3
    # the saved grid is the final, non-uniform one, and its intervals tile the period
    fr = np.asarray(saved.grid["fractions"])
    assert fr.size == passes[-1]["intervals"] == saved.nodes.X.shape[0] > 12
    assert fr.sum() == pytest.approx(1.0, abs=1e-12) and np.ptp(fr) > 0
    # each pass meets a finer interval mismatch than the one before
    errors = [q["interval_error"] for q in passes]
    assert errors[-1] < errors[0], errors


def _write_problem(tmp_path, ocp_text: str):
    src = lk.load_problem("kite_surf/optimal_steering").file
    text = Path(src).read_text()
    text = text[: text.index("[ocp]")] + ocp_text
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


BASE = """[ocp]
free_controls = ["bar_angle"]
horizon = { fixed = { value = 12.0, unit = "tau" } }
[[ocp.objective]]
term = "mean_output"
output = "line_pull"
component = 0
"""


@pytest.mark.parametrize(
    "extra, key, words",
    [
        ('[[ocp.bounds]]\nname = "no_such"\nlower = 0.0\n', "ocp.bounds[0].name", "unknown variable"),
        ('[[ocp.bounds]]\nname = "alpha"\nlower = 0.3\n', "ocp.bounds[0].lower", "unit"),
        (
            '[[ocp.waypoints]]\nname = "varphi"\nfraction = 1.5\nupper = { value = 0, unit = "rad" }\n',
            "ocp.waypoints[0].fraction",
            "fraction",
        ),
        ("[ocp.homotopy]\nstages = [0.0, 0.5]\n", "ocp.homotopy.stages", "last homotopy stage"),
        ('[ocp.solver]\nordering = "nested"\n', "ocp.solver.ordering", "metis"),
        (
            "[ocp.solver.ipopt]\nmumps_pivot_order = true\n",
            "ocp.solver.ipopt.mumps_pivot_order",
            "strings or numbers",
        ),
        ("[ocp.solver]\nblas_threads = -1\n", "ocp.solver.blas_threads", "outside [0, inf)"),
    ],
)
def test_bad_ocp_section_names_file_and_key(tmp_path, extra, key, words):
    path = _write_problem(tmp_path, BASE + extra)
    with pytest.raises(ProblemError) as err:
        lk.load_problem(path)
    msg = str(err.value)
    assert str(path) in msg and key in msg and words in msg, msg


def test_solver_section_reads_into_typed_options(tmp_path):
    text = (
        '[ocp.solver]\ncompile = true\nordering = "amd"\nblas_threads = 0\n[ocp.solver.ipopt]\nmax_soc = 2\n'
    )
    spec = lk.load_problem(_write_problem(tmp_path, BASE + text)).ocp.spec
    s = spec.solver
    assert (s.compile, s.ordering, s.blas_threads, dict(s.extra)) == (True, "amd", 0, {"max_soc": 2})
    # defaults: interpreted kernels, METIS, one BLAS thread
    d = lk.load_problem(_write_problem(tmp_path, BASE)).ocp.spec.solver
    assert (d.compile, d.ordering, d.blas_threads, dict(d.extra)) == (False, "metis", 1, {})


def test_unknown_objective_output_is_reported(tmp_path):
    path = _write_problem(tmp_path, BASE.replace('output = "line_pull"', 'output = "line_pul"'))
    with pytest.raises(ProblemError, match="unknown output 'line_pul'"):
        lk.load_problem(path)


def test_problem_without_ocp_section_says_so():
    prob = lk.load_problem("kite_surf/pull_up")
    assert prob.ocp is None
    with pytest.raises(ProblemError, match=r"no \[ocp\] section"):
        prob.solve()
    assert math.isfinite(prob.time_scale)


@pytest.fixture(scope="module")
def pumping():
    prob = lk.load_problem("kite_flex/pumping_cycle")
    return prob, prob.solve()


def test_pumping_cycle_converges_closes_and_respects_bounds(pumping):
    prob, sol = pumping
    assert sol.success, sol.summary()
    assert np.max(np.abs(sol.nodes.X[0, :, 0] - sol.nodes.XN)) < 1e-8
    assert_ocp_bounds_hold(prob, sol)
    tj = sol.trajectory
    # the cycle really pumps: reel-out under higher tension than reel-in
    v, T = tj.signals["reel_speed"], tj.signals["tension_ground"]
    assert v.max() > 1.0 and v.min() < -1.0
    assert T[v > 0.5].mean() > 1.5 * T[v < -0.5].mean()


def test_pumping_cycle_resimulates(pumping):
    _, sol = pumping
    # measured on the default 100 x 3 Radau grid: 7.4e-5 interval by interval, 7.8e-5
    # over the whole period (this orbit is open-loop stable, errors do not grow); the
    # error sits in the pitch rate, whose fast mode (-330 per tau) the bridle drives
    # (80 intervals: 1.4e-4)
    assert sol.interval_error < 1e-4, sol.summary()
    assert sol.resimulation_error < 1e-4, sol.summary()


@pytest.mark.slow
def test_pumping_cycle_fine_grid_resimulates_within_1e_4():
    sol = lk.load_problem("kite_flex/pumping_cycle").solve(intervals=120)
    assert sol.success
    assert sol.resimulation_error < 1e-4, sol.summary()  # measured 4.3e-5


def test_pumping_power_is_positive_and_below_loyd_limit(pumping):
    prob, sol = pumping
    P = sol.objective
    assert P > 0.0
    assert P == pytest.approx(prob.ocp.expected["objective"], rel=prob.ocp.expected["rel_tol"])
    # Loyd's crosswind limit (2/27) rho S C_L (C_L/C_D)^2 v_w^3 with the model's own
    # linear aerodynamics (body axes, x forward, z down) at the cycle's mean alpha
    ps = prob.parameters
    alpha = float(np.mean(sol.trajectory.signals["alpha"]))
    cx = ps["aero.Cx0"] + ps["aero.Cxalpha"] * alpha
    cz = ps["aero.Cz0"] + ps["aero.Czalpha"] * alpha
    cl = -cz * np.cos(alpha) + cx * np.sin(alpha)
    cd = -cx * np.cos(alpha) - cz * np.sin(alpha)
    assert cl > 0 and cd > 0
    loyd = 2 / 27 * ps["environment.air_density"] * ps["kite.area"] * cl * (cl / cd) ** 2
    loyd *= ps["environment.wind_speed"] ** 3
    assert P < loyd


@pytest.mark.slow  # two more solves of the 100 x 3 cycle
@pytest.mark.parametrize("seed", [1, 2])
def test_pumping_cycle_optimum_survives_round_off_in_its_start(pumping, seed):
    """Reproducibility on any machine: the cold start perturbed by 1e-12 (relative, the
    size of another BLAS kernel's or CPU's rounding) reaches the declared start's optimum
    within 0.5 % (the band a bundled problem's optimum must hold; this problem's spread
    measured 0.00 %, bench/ap2_reproducibility.md)."""
    from laksa_ocp.ocp.problem_setup import solve_problem

    prob, sol = pumping
    perturbed = solve_problem(prob, refine=0, perturbation=1e-12, seed=seed)
    assert perturbed.success, perturbed.summary()
    assert perturbed.objective == pytest.approx(sol.objective, rel=5e-3)


@pytest.mark.slow  # two solves with their builds: 74 s on a loaded 2-core machine
def test_multistart_keeps_the_best_start_and_reports_the_spread(tmp_path):
    """Two cold starts of the steering problem (on 12 intervals, to stay quick), the
    second perturbed by 1e-12 (relative): each converges and the optima agree within
    0.5 % (round-off in the start, like another BLAS kernel, must not change the
    optimum); the kept solution is the start of least cost, and its record lists every
    start."""
    f = tmp_path / "ms.toml"
    f.write_text(
        'extends = "kite_surf/optimal_steering"\n[ocp.collocation]\nintervals = 12\n'
        "[ocp.multistart]\nstarts = 2\nperturbation = 1e-12\nseed = 1\n"
    )
    multi = lk.load_problem(f).solve()
    ms = multi.stats["multistart"]
    assert [(r["horizon_factor"], r["seed"]) for r in ms["starts"]] == [(1.0, None), (1.0, 2)]
    assert all(r["success"] for r in ms["starts"]), ms
    assert ms["relative_spread"] <= 5e-3, ms
    kept = ms["starts"][ms["kept"]]
    assert kept["cost"] == min(r["cost"] for r in ms["starts"])
    assert multi.objective == pytest.approx(kept["objective"], rel=1e-12)
    assert multi.transcription.N == 12
