"""Mesh refinement by re-simulation (:mod:`laksa_ocp.ocp.refine`) on a small model
whose difficulty is local in time: an oscillator ``x'' = -w(t)^2 x + u`` whose
frequency rises from 1 to 13 rad/s around ``t = 0.5`` and falls back, steered from
``x = 1`` at rest to rest at the origin with minimum control energy."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp import (
    Bound,
    Collocation,
    Horizon,
    OcpSpec,
    Refinement,
    SolverOptions,
    Term,
    Transcription,
    Waypoint,
    refine,
    solve,
)
from laksa_ocp.ocp.collocation import guess_from_samples
from laksa_ocp.ocp.refine import (
    grid_continuation,
    refined_guess,
    refined_multipliers,
    split_counts,
    split_grid,
)
from tests.toy_models import one_dof_model


def _chirp_force(t, y, u):
    w = 1.0 + 12.0 * ca.exp(-(((t - 0.5) / 0.08) ** 2))
    return -(w**2) * y[0] + u[0]


CHIRP = one_dof_model("chirp", _chirp_force, outputs=("push_squared",))
QUIET = SolverOptions(tol=1e-12, acceptable_tol=1e-10, print_level=0)


def spec(N: int, **kw) -> OcpSpec:
    return OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "push_squared"}),),
        periodic=False,
        initial={"x": 1.0, "x_dot": 0.0},
        final={"x": 0.0, "x_dot": 0.0},
        free_controls=("push",),
        bounds=(Bound("push", -50.0, 50.0),),
        collocation=Collocation(intervals=N, degree=3),
        solver=QUIET,
        **kw,
    )


def solved(N: int, **kw):
    tr = Transcription(CHIRP, np.zeros(0), spec(N, **kw))
    g = guess_from_samples(tr, 1.0, lambda s: (np.array([1.0 - s, -1.0]), np.zeros(1)))
    sol = solve(tr, g)
    assert sol.transcription is tr
    assert sol.success, sol.summary()
    return sol


@pytest.fixture(scope="module")
def coarse():
    return solved(10)


def test_split_counts_and_grid():
    tol = 1e-4
    counts = split_counts(np.array([1e-5, 1e-4, 2e-4, 9e-4, 1.0]), tol, max_split=4)
    # within tolerance: kept; above: ceil(sqrt(e / tol)) parts, at least 2, at most 4
    assert counts.tolist() == [1, 1, 2, 3, 4]
    fr = np.array([0.5, 0.25, 0.25])
    g = split_grid(fr, np.array([2, 1, 3]))
    assert g.fractions.sum() == pytest.approx(1.0, abs=1e-15)
    assert g.parent.tolist() == [0, 0, 1, 2, 2, 2]
    assert g.parts.tolist() == [2, 2, 1, 3, 3, 3]
    # every old boundary is a new one
    old = np.cumsum(fr)
    new = np.cumsum(g.fractions)
    assert all(np.min(np.abs(new - b)) < 1e-15 for b in old)
    assert np.allclose(g.end - g.start, 1.0 / g.parts)


def test_refined_guess_is_the_old_polynomial(coarse):
    old = coarse.transcription
    counts = np.where(np.arange(old.N) % 2 == 0, 3, 1)
    grid = split_grid(old.fractions, counts)
    coll = replace(old.spec.collocation, intervals=len(grid.fractions), grid=tuple(grid.fractions))
    new = Transcription(CHIRP, np.zeros(0), replace(old.spec, collocation=coll))
    g = refined_guess(old, coarse.nodes, new, grid)
    rng = np.random.default_rng(1)
    for q in rng.choice(new.N, 6, replace=False):
        k = grid.parent[q]
        for r in rng.uniform(0, 1, 3):
            s = grid.start[q] + (grid.end[q] - grid.start[q]) * r
            # a degree-d polynomial restricted to a sub-interval is the same polynomial
            child = g.X[q] @ new.scheme.basis_at(r)
            parent = coarse.nodes.X[k] @ old.scheme.basis_at(s)
            assert np.allclose(child, parent, rtol=0, atol=1e-12)
        assert np.array_equal(g.V[q], coarse.nodes.V[k])


def test_mapped_multipliers_without_a_split_are_the_same(coarse):
    tr = coarse.transcription
    grid = split_grid(tr.fractions, np.ones(tr.N, dtype=int))
    lam_x, lam_g = refined_multipliers(tr, coarse.multipliers, tr, grid)
    assert np.allclose(lam_x, coarse.multipliers[0], rtol=1e-13, atol=1e-15)
    # continuity multipliers inside a parent are interpolated; with no split there are
    # none, so every block is reproduced
    assert np.allclose(lam_g, coarse.multipliers[1], rtol=1e-13, atol=1e-15)


def test_warm_start_from_mapped_multipliers_is_cheap(coarse):
    tr = coarse.transcription
    grid = split_grid(tr.fractions, np.full(tr.N, 2))
    coll = replace(tr.spec.collocation, intervals=len(grid.fractions), grid=tuple(grid.fractions))
    new = Transcription(CHIRP, np.zeros(0), replace(tr.spec, collocation=coll))
    guess = refined_guess(tr, coarse.nodes, new, grid)
    warm = solve(new, guess, multipliers=refined_multipliers(tr, coarse.multipliers, new, grid))
    cold = solve(new, guess)
    assert warm.success and cold.success
    assert warm.objective == pytest.approx(cold.objective, rel=1e-9)
    # the mapped multipliers put IPOPT near the new KKT point: fewer iterations than
    # the same primal start with IPOPT's own multiplier initialisation
    assert warm.stats["iterations"] < cold.stats["iterations"], (warm.stats, cold.stats)


def test_refinement_meets_its_tolerance_where_it_is_needed(coarse):
    tol = 1e-6
    assert coarse.interval_error > 100 * tol  # the coarse grid misses the fast part
    sol = refine(coarse, Refinement(passes=5, tolerance=tol, max_split=4))
    info = sol.stats["refinement"]
    assert sol.success and sol.interval_errors.max() <= tol, info
    assert info["stopped"].startswith("every interval within")
    tr = sol.transcription
    h = tr.fractions
    mid = np.concatenate([[0.0], np.cumsum(h)[:-1]]) + h / 2
    # the short intervals are where the frequency peaks
    assert h[np.abs(mid - 0.5) < 0.1].max() < h[np.abs(mid - 0.5) > 0.3].min()
    # the same number of intervals spread uniformly misses the tolerance: the grid went
    # where it was needed (the objective is not compared: the refinement controls the
    # state error for the given controls, not the control parametrisation's O(h^2))
    uniform = solved(tr.N)
    assert uniform.interval_error > 3 * tol, uniform.interval_error
    # statistics add up over the passes
    passes = info["passes"]
    assert passes[0]["intervals"] == 10 and passes[-1]["intervals"] == tr.N
    assert sol.stats["iterations"] == sum(p["iterations"] for p in passes)


def test_refinement_stops_at_max_intervals_and_keeps_the_solution(coarse):
    sol = refine(coarse, Refinement(passes=3, tolerance=1e-9, max_intervals=12))
    assert sol.transcription is coarse.transcription and "refinement" not in coarse.stats
    assert "max_intervals = 12" in sol.stats["refinement"]["stopped"]
    assert sol.success and sol.objective == coarse.objective


def test_waypoints_follow_the_boundaries_of_a_nonuniform_grid():
    grid = (0.4, 0.1, 0.1, 0.4)
    s = spec(4, waypoints=(Waypoint(0.5, "x", -1.0, 1.0),))
    tr = Transcription(CHIRP, np.zeros(0), replace(s, collocation=Collocation(4, 3, grid=grid)))
    assert tr.boundary_index(0.5) == 2 and tr.boundary_index(0.45) == 1 and tr.boundary_index(1.0) == 4
    uniform = Transcription(CHIRP, np.zeros(0), s)
    assert [uniform.boundary_index(f) for f in (0.0, 0.5, 0.74, 1.0)] == [0, 2, 3, 4]


def test_refinement_section_is_checked(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\npasses = -1\n')
    with pytest.raises(ProblemError, match=r"bad\.toml.*ocp\.refinement\.passes.*outside"):
        lk.load_problem(f)
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\npasses = 2\nmax_split = 1\n')
    with pytest.raises(ProblemError, match=r"max_split"):
        lk.load_problem(f)
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\npasses = 2\ntolerance = 1e-5\n')
    r = lk.load_problem(f).ocp.spec.refinement
    assert (r.passes, r.tolerance, r.max_split) == (2, 1e-5, 4)


def test_grid_continuation_reaches_the_fine_grid_optimum():
    """A convex problem: continuing the 5-interval optimum to 10 intervals gives the
    10-interval optimum, cheaply, and the statistics of both solves."""
    coarse = solved(5)
    fine = grid_continuation(coarse, 2)
    direct = solved(10)
    assert fine.success and fine.transcription.N == 10
    assert fine.transcription.spec.collocation.grid is None  # still a uniform grid
    assert fine.objective == pytest.approx(direct.objective, rel=1e-9)
    assert fine.stats["coarse_start"]["objective"] == coarse.objective
    assert [st["intervals"] for st in fine.stats["stages"]] == [5, 10]
    assert fine.stats["iterations"] == coarse.stats["iterations"] + fine.stats["stages"][-1]["iterations"]
    assert fine.stats["stages"][-1]["iterations"] < direct.stats["iterations"]


def test_coarse_intervals_must_divide_the_grid(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(
        'extends = "kite_flex/ap2_pumping"\n[ocp.homotopy]\nstages = [0.0, 1.0]\ncoarse_intervals = 15\n'
    )
    with pytest.raises(ProblemError, match=r"bad\.toml.*coarse_intervals.*must divide.*40"):
        lk.load_problem(f)
    f.write_text(
        'extends = "kite_flex/ap2_pumping"\n[ocp.homotopy]\nstages = [0.0, 1.0]\ncoarse_intervals = 0\n'
    )
    with pytest.raises(ProblemError, match=r"bad\.toml.*ocp\.homotopy\.coarse_intervals.*outside"):
        lk.load_problem(f)


def test_on_grid_shares_the_point_kernels_and_gives_the_same_derivatives(coarse):
    tr = coarse.transcription
    coll = Collocation(intervals=7, degree=3, grid=(1, 2, 1, 1, 3, 1, 1))
    shared = tr.on_grid(coll)
    fresh = Transcription(CHIRP, np.zeros(0), replace(tr.spec, collocation=coll))
    h_shared, h_fresh = shared.structured_hessian(), fresh.structured_hessian()
    j_shared, j_fresh = shared.structured_jacobian(), fresh.structured_jacobian()
    assert shared.point_kernels is tr.point_kernels
    assert shared.point_kernels["hessian"] is tr.point_kernels["hessian"]
    rng = np.random.default_rng(3)
    w = rng.normal(size=shared.n_w)
    p = shared.parameters()
    lam_g = rng.normal(size=shared.lbg.size)
    np.testing.assert_allclose(
        np.asarray(h_shared(w, p, 1.0, lam_g)), np.asarray(h_fresh(w, p, 1.0, lam_g)), rtol=1e-13, atol=1e-13
    )
    np.testing.assert_allclose(
        np.asarray(j_shared(w, p)[1]), np.asarray(j_fresh(w, p)[1]), rtol=1e-13, atol=1e-13
    )
