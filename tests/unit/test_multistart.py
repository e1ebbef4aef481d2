"""``[ocp.multistart]``: its reader, the perturbed cold start, the choice of the kept
start and the spread (the solves themselves: ``tests/integration/test_ocp_problems.py``)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp.multistart import MAX_STARTS, Multistart, best_start, perturbed_sampler, spread
from tests.conftest import TRACTION_LOOP_ONE_START

BASE = 'extends = "kite_flex/ap2_pumping"\n'


def _read(tmp_path, text: str, base: str = BASE):
    f = tmp_path / "ms.toml"
    f.write_text(base + text)
    return lk.load_problem(f)


def test_multistart_reads_into_its_options(tmp_path):
    prob = _read(tmp_path, "[ocp.multistart]\nstarts = 3\nperturbation = 1e-12\nseed = 7\n")
    ms = prob.ocp.multistart
    assert (ms.starts, ms.perturbation, ms.seed) == (3, 1e-12, 7)
    assert ms.start_seeds() == [None, 8, 9]
    assert ms.plan() == [(1.0, None), (1.0, 8), (1.0, 9)]
    two = _read(tmp_path, "[ocp.multistart]\nhorizon_factors = [1.0, 1.5]\n").ocp.multistart
    assert two.plan() == [(1.0, None), (1.5, None)] and two.total == 2
    assert lk.load_problem("kite_surf/optimal_steering").ocp.multistart == Multistart()


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("starts = 0\nperturbation = 1e-6", r"ms\.toml.*ocp\.multistart\.starts.*outside"),
        (f"starts = {MAX_STARTS + 1}\nperturbation = 1e-6", r"ocp\.multistart\.starts.*outside"),
        ("starts = 2\nperturbation = -1e-6", r"ocp\.multistart\.perturbation.*outside"),
        ("starts = 2\nperturbation = 0.9", r"ocp\.multistart\.perturbation.*outside \[0, 0\.5\]"),
        ("starts = 2", r"ocp\.multistart\.starts.*needs a perturbation"),
        ("starts = 2\nperturbation = 1e-6\nspread = 1", r"ocp\.multistart\.spread.*unknown key"),
        ("horizon_factors = []", r"ocp\.multistart\.horizon_factors.*non-empty list"),
        ("horizon_factors = [1.0, 20.0]", r"ocp\.multistart\.horizon_factors.*\[0\.1, 10\]"),
        (
            f"starts = {MAX_STARTS}\nperturbation = 1e-6\nhorizon_factors = [1.0, 2.0]",
            r"ocp\.multistart\.starts.*at most",
        ),
    ],
)
def test_bad_multistart_names_file_and_key(tmp_path, text, words):
    with pytest.raises(ProblemError, match=words):
        _read(tmp_path, "[ocp.multistart]\n" + text + "\n")


def test_perturbed_sampler_scales_every_value_by_a_fixed_factor():
    def sample(s):
        return np.array([1.0 + s, -2.0, 3.0]), np.array([0.5])

    same = perturbed_sampler(sample, sample(0.0)[0], 1e-12, None)
    assert same is sample
    p = perturbed_sampler(sample, sample(0.0)[0], 1e-3, seed=4)
    q = perturbed_sampler(sample, sample(0.0)[0], 1e-3, seed=4)
    for s in (0.0, 0.7):
        x, v = p(s)
        fx = x / sample(s)[0]
        # the same factors at every time, reproducible from the seed, of the asked size
        np.testing.assert_allclose(fx, p(0.0)[0] / sample(0.0)[0], rtol=1e-15)
        np.testing.assert_array_equal(x, q(s)[0])
        assert np.all(np.abs(fx - 1.0) < 6e-3) and np.any(fx != 1.0)
        assert v[0] != 0.5 and abs(v[0] / 0.5 - 1.0) < 6e-3
    other = perturbed_sampler(sample, sample(0.0)[0], 1e-3, seed=5)
    assert not np.array_equal(other(0.0)[0], p(0.0)[0])


def _sol(success, cost, objective=1.0, period=2.0):
    return SimpleNamespace(success=success, cost=cost, objective=objective, period=period)


def test_best_start_is_the_converged_one_of_least_cost():
    sols = [_sol(True, -1.0), _sol(False, -5.0), _sol(True, -2.0), _sol(True, float("nan"))]
    assert best_start(sols) == 2
    assert best_start([_sol(False, 3.0), _sol(False, 1.0)]) == 1


def test_spread_over_the_converged_starts():
    recs = [
        {"success": True, "objective": 100.0, "period_s": 30.0},
        {"success": True, "objective": 99.0, "period_s": 31.0},
        {"success": False, "objective": 10.0, "period_s": 5.0},
    ]
    out = spread(recs)
    assert out["objective_min"] == 99.0 and out["objective_max"] == 100.0
    assert out["relative_spread"] == pytest.approx(0.01)
    assert (out["period_min_s"], out["period_max_s"]) == (30.0, 31.0)
    assert np.isnan(spread(recs[2:])["relative_spread"])


def test_one_start_is_scaled_by_its_horizon_factor(tmp_path, monkeypatch):
    """A single declared start (``horizon_factors = [f]``) and a perturbed solve both use
    the horizon guess scaled by the first factor (no solve: the start's setup is caught)."""
    from laksa_ocp.ocp import problem_setup

    seen = []

    def caught(problem, setup, perturbation, seed, parametric=False):
        seen.append((setup.horizon_guess_tau, seed))
        return SimpleNamespace(success=False, stats={}, problem="")

    monkeypatch.setattr(problem_setup, "_solve_from_start", caught)
    prob = _read(tmp_path, "[ocp.multistart]\nhorizon_factors = [1.6]\n")
    base = lk.load_problem("kite_surf/optimal_steering")  # any problem of one plain start
    problem_setup.solve_problem(prob, refine=0)
    problem_setup.solve_problem(prob, refine=0, perturbation=1e-12, seed=3)
    problem_setup.solve_problem(base, refine=0)
    tau = prob.ocp.horizon_guess_tau
    assert seen[:2] == [(pytest.approx(1.6 * tau, rel=1e-15), None), (pytest.approx(1.6 * tau, rel=1e-15), 3)]
    assert seen[2] == (base.ocp.horizon_guess_tau, None)  # factor 1: unchanged


def test_select_on_coarse_reads_and_defaults_off(tmp_path):
    on = _read(tmp_path, "[ocp.multistart]\nstarts = 2\nperturbation = 1e-3\nselect_on_coarse = true\n")
    assert on.ocp.multistart.select_on_coarse is True
    assert Multistart().select_on_coarse is False
    with pytest.raises(ProblemError, match=r"ocp\.multistart\.select_on_coarse"):
        _read(tmp_path, '[ocp.multistart]\nselect_on_coarse = "yes"\n')


POINT_MASS = 'extends = "point_mass/traction_loop"\n'


def _point_mass(tmp_path, text: str):
    return _read(tmp_path, text, POINT_MASS)


def test_a_perturbed_multistart_perturbs_every_start(tmp_path):
    """A round-off perturbation (``perturbation``/``seed`` of ``solve_problem``) of a
    problem with several starts runs every start, each perturbed further (another
    machine rounds every start differently), instead of the first start alone. The
    small point-mass loop: a few seconds."""
    from laksa_ocp.ocp.problem_setup import solve_problem

    prob = _point_mass(tmp_path, "[ocp.multistart]\nstarts = 2\nperturbation = 1e-3\nseed = 1\n")
    plain = solve_problem(prob, refine=0)
    rounded = solve_problem(prob, refine=0, perturbation=1e-12, seed=5)
    for sol in (plain, rounded):
        assert [(r["horizon_factor"], r["seed"]) for r in sol.stats["multistart"]["starts"]] == [
            (1.0, None),
            (1.0, 2),
        ]
    assert rounded.stats["perturbation"] == {"relative": 1e-12, "seed": 5}
    assert "perturbation" not in plain.stats
    # the first start is perturbed as a single start would be: the same solve, on the
    # same machine the same path (the same arithmetic: equal to round-off)
    single = solve_problem(lk.load_problem(TRACTION_LOOP_ONE_START), refine=0, perturbation=1e-12, seed=5)
    first = rounded.stats["multistart"]["starts"][0]
    assert first["objective"] == pytest.approx(single.objective, rel=1e-9)
    assert first["iterations"] == single.stats["iterations"]


def test_select_on_coarse_continues_only_the_best_coarse_start(tmp_path):
    """With ``select_on_coarse`` the starts are solved on the coarse grid, compared there
    (the records carry the coarse optima), and the best one alone is continued to the
    declared grid; the kept record is the start of least coarse cost."""
    from laksa_ocp.ocp.problem_setup import solve_problem

    prob = _point_mass(
        tmp_path,
        "[ocp.homotopy]\nstages = [0.0, 1.0]\ntracking_weight = 1.0\ncoarse_intervals = 10\n"
        "[ocp.multistart]\nstarts = 3\nperturbation = 1e-2\nseed = 1\nselect_on_coarse = true\n",
    )
    sol = solve_problem(prob, refine=0)
    ms = sol.stats["multistart"]
    assert ms["compared_on_intervals"] == 10 and sol.transcription.N == 20
    assert len(ms["starts"]) == 3
    kept = ms["starts"][ms["kept"]]
    assert kept["cost"] == min(r["cost"] for r in ms["starts"] if r["success"])
    assert sol.stats["coarse_start"]["intervals"] == 10
    # the fine solve is the kept coarse optimum continued: the coarse record is that start's
    assert sol.stats["coarse_start"]["objective"] == pytest.approx(kept["objective"], rel=1e-12)
