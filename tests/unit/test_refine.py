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
    TIGHTENING,
    bound_excess,
    control_starts,
    grid_continuation,
    integrated_guess,
    refined_guess,
    refined_multipliers,
    split_counts,
    split_grid,
    tightened_solves,
    widened_bounds,
)
from tests.toy_models import one_dof_model


def _chirp_force(t, y, u):
    w = 1.0 + 12.0 * ca.exp(-(((t - 0.5) / 0.08) ** 2))
    return -(w**2) * y[0] + u[0]


CHIRP = one_dof_model("chirp", _chirp_force, outputs=("push_squared",))
QUIET = SolverOptions(tol=1e-12, acceptable_tol=1e-10, print_level=0)


def spec(N: int, **kw) -> OcpSpec:
    kw.setdefault("bounds", (Bound("push", -50.0, 50.0),))
    return OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "push_squared"}),),
        periodic=False,
        initial={"x": 1.0, "x_dot": 0.0},
        final={"x": 0.0, "x_dot": 0.0},
        free_controls=("push",),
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
    # every old boundary is a new one
    old = np.cumsum(fr)
    new = np.cumsum(g.fractions)
    assert all(np.min(np.abs(new - b)) < 1e-15 for b in old)
    parts = np.bincount(g.parent)[g.parent]
    assert parts.tolist() == [2, 2, 1, 3, 3, 3]
    assert np.allclose(g.end - g.start, 1.0 / parts)  # equal parts of each parent


def test_graded_split_starts_short_at_a_control_jump():
    tol = 1e-4
    errors = np.array([9e-4, 9e-4, 5.9e-3, 5.9e-3, 5e-5])
    graded = np.array([True, False, True, False, True])
    # graded: the first part, 1 / (2^m - 1) of the interval, meets the tolerance at
    # order 2: 2^m - 1 >= sqrt(e / tol), so 2 parts for 9e-4 (3 equal ones otherwise)
    # and 4 for 5.9e-3 (the cap of 4 equal ones, 8 uncapped)
    assert split_counts(errors, tol, 4, graded).tolist() == [2, 3, 4, 4, 1]
    assert split_counts(errors, tol, 8).tolist() == [3, 3, 8, 8, 1]
    # counted for a quarter of the tolerance: twice the ratio, and still 1 within it
    assert split_counts(errors, tol, 16, target=0.25).tolist() == [6, 6, 16, 16, 1]
    g = split_grid(np.array([0.6, 0.4]), np.array([3, 2]), np.array([True, False]))
    np.testing.assert_allclose(g.fractions, [0.6 / 7, 1.2 / 7, 2.4 / 7, 0.2, 0.2], rtol=1e-14)
    np.testing.assert_allclose(g.start, [0, 1 / 7, 3 / 7, 0, 0.5], rtol=1e-14)
    np.testing.assert_allclose(g.end, [1 / 7, 3 / 7, 1, 0.5, 1], rtol=1e-14)
    held = Collocation(intervals=5, control_index=(0, 0, 1, 2, 2))
    tr = Transcription(CHIRP, np.zeros(0), replace(spec(5), collocation=held))
    assert control_starts(tr).tolist() == [True, False, True, True, False]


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


def _flown(x0: np.ndarray, t0: float, push: float, times: np.ndarray) -> np.ndarray:
    """The chirp oscillator integrated by SciPy (independent of CVODES) from ``x0`` at
    ``t0`` under a constant push, at ``times``."""
    from scipy.integrate import solve_ivp

    def f(t, y):
        w = 1.0 + 12.0 * np.exp(-(((t - 0.5) / 0.08) ** 2))
        return [y[1], -(w**2) * y[0] + push]

    out = solve_ivp(
        f, (min(t0, times[0]), times[-1]), x0, t_eval=times, rtol=1e-11, atol=1e-13, method="DOP853"
    )
    return out.y.T


@pytest.mark.parametrize("whole_horizon", [False, True])
def test_integrated_guess_flies_the_parent_decisions(coarse, whole_horizon):
    old, nodes = coarse.transcription, coarse.nodes
    grid = split_grid(old.fractions, np.where(np.arange(old.N) % 3 == 0, 3, 2))
    coll = replace(old.spec.collocation, intervals=len(grid.fractions), grid=tuple(grid.fractions))
    new = Transcription(CHIRP, np.zeros(0), replace(old.spec, collocation=coll))
    g = integrated_guess(old, nodes, new, grid, whole_horizon=whole_horizon)
    assert np.array_equal(g.V, nodes.V[grid.parent]) and g.T == nodes.T
    times = new.node_times(g.T)
    starts = np.concatenate([[0.0], np.cumsum(old.fractions)[:-1]]) * nodes.T
    for k in range(old.N):
        mine = np.flatnonzero(grid.parent == k)
        x0 = nodes.X[k, :, 0] if not whole_horizon or k == 0 else g.X[mine[0], :, 0]
        # from the parent's own node (or carried on from the previous parent)
        np.testing.assert_allclose(g.X[mine[0], :, 0], nodes.X[k, :, 0] if not whole_horizon else x0)
        t = np.concatenate([times[q] for q in mine])
        at, where = np.unique(t, return_inverse=True)
        ref = _flown(x0, starts[k], float(nodes.V[k, 0]), at)[where]
        got = np.concatenate([g.X[q].T for q in mine])
        # two integrators at relative tolerances 1e-10 and 1e-11: their global errors
        # over a parent interval of the chirp, with rates up to 13 rad/s, stay ~1e-8
        np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9)
        # the parts of a parent join without a jump
        for a, b in zip(mine[:-1], mine[1:], strict=True):
            np.testing.assert_array_equal(g.X[a, :, -1], g.X[b, :, 0])
    if whole_horizon:  # continuous across the old boundaries too, the end integrated
        for q in range(new.N - 1):
            np.testing.assert_array_equal(g.X[q, :, -1], g.X[q + 1, :, 0])
        np.testing.assert_array_equal(g.XN, g.X[-1, :, -1])
        np.testing.assert_allclose(g.X[0, :, 0], nodes.X[0, :, 0])
    else:
        np.testing.assert_array_equal(g.XN, nodes.XN)


def test_integrated_start_outside_the_bounds_is_tightened_back():
    """A rate bound active at the coarse nodes is crossed between them: the integrated
    start on the split grid leaves it, and the tightening solves end within it at the
    optimum reached from the polynomials."""
    bounds = (Bound("push", -50.0, 50.0), Bound("x_dot", -2.0, 10.0))
    coarse = solved(10, bounds=bounds)
    old = coarse.transcription
    grid = split_grid(old.fractions, np.full(old.N, 3))
    coll = replace(old.spec.collocation, intervals=len(grid.fractions), grid=tuple(grid.fractions))
    new = old.on_grid(coll)
    start = integrated_guess(old, coarse.nodes, new, grid)
    below, above = bound_excess(new, start)
    assert below.max() > 1e-4 and not above.any()  # measured 6e-4 below x_dot >= -2
    lbw = new.lbw.copy()
    with pytest.raises(RuntimeError), widened_bounds(new, below, above):
        assert np.array_equal(new.lbw, lbw - below)
        raise RuntimeError
    assert np.array_equal(new.lbw, lbw)  # restored, also on an exception
    lam = refined_multipliers(old, coarse.multipliers, new, grid)
    tries = tightened_solves(new, start, lam, "intervals")
    assert len(tries) == len(TIGHTENING) and all(t.success for t in tries), [t.status for t in tries]
    last = tries[-1]
    # IPOPT's default bound relaxation: 1e-8 relative
    assert last.nodes.X[:, 1, :].min() >= -2.0 * (1 + 2e-8)
    assert np.isfinite(last.interval_error) and np.isnan(tries[0].interval_error)
    direct = solve(new, refined_guess(old, coarse.nodes, new, grid))
    # one convex problem: the same optimum to the solver's tolerance
    assert last.objective == pytest.approx(direct.objective, rel=1e-7)
    within = refined_guess(old, coarse.nodes, new, grid)
    assert tightened_solves(new, replace(within, X=np.clip(within.X, -1.0, 1.0)), lam, False) == []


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
    # the same primal start with IPOPT's own multiplier initialisation. An iteration
    # count, asserted on purpose as the point of the test: this toy problem is convex
    # and tiny, so round-off cannot change IPOPT's path, and the gap is wide (3 against 7)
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
    assert (r.passes, r.tolerance, r.max_split, r.split_target) == (2, 1e-5, 4, 1.0)
    for bad in ("1.5", "0"):
        f.write_text(f'extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\nsplit_target = {bad}\n')
        with pytest.raises(ProblemError, match=r"bad\.toml.*ocp\.refinement\.split_target.*outside"):
            lk.load_problem(f)
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\nguess = "splines"\n')
    with pytest.raises(ProblemError, match=r"bad\.toml.*ocp\.refinement\.guess.*horizon"):
        lk.load_problem(f)
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\nguess = "horizon"\n')
    assert lk.load_problem(f).ocp.spec.refinement.guess == "horizon"


def test_split_target_counts_more_parts_in_one_pass(coarse):
    """Counting the parts for a quarter of the tolerance splits about twice as finely in
    a pass (sqrt(4) at the assumed order 2): more intervals, a smaller mismatch (measured
    26 intervals at 1.5e-5 against 43 at 3.0e-6)."""
    tol = 1e-4
    plain = refine(coarse, Refinement(passes=1, tolerance=tol, max_split=16))
    target = refine(coarse, Refinement(passes=1, tolerance=tol, max_split=16, split_target=0.25))
    assert target.transcription.N > 1.4 * plain.transcription.N
    assert target.interval_errors.max() < 0.5 * plain.interval_errors.max()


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
    # the continued solve is cheaper than the direct one: an iteration count asserted on
    # purpose, robust across machines for this tiny convex problem (3 against 9)
    assert fine.stats["stages"][-1]["iterations"] < direct.stats["iterations"]
    # refining it keeps the record of its coarse start
    refined = refine(fine, Refinement(passes=1, tolerance=1e-9))
    assert refined.transcription.N > 10
    assert refined.stats["coarse_start"] == fine.stats["coarse_start"]
    assert [st["intervals"] for st in refined.stats["stages"]] == [5, 10, refined.transcription.N]


def test_grid_continuation_raises_the_degree_to_the_declared_optimum():
    """5 intervals of degree 2, split to 10 and raised to degree 3: the 10 x 3 optimum of
    the direct solve (a convex problem: one optimum), the polynomials and multipliers
    read at the new points, and every solve recorded with its grid."""
    coarse_sol = solve(*_on_grid(5, 2))
    fine = grid_continuation(coarse_sol, 2, (3,))
    direct = solved(10)
    assert fine.success and fine.transcription.N == 10 and fine.transcription.d == 3
    # both are IPOPT optima of the same NLP to tol 1e-12: equal to round-off
    assert fine.objective == pytest.approx(direct.objective, rel=1e-9)
    assert [st["intervals"] for st in fine.stats["stages"]] == [5, 10, 10]


def _on_grid(N: int, degree: int):
    base = spec(N)
    collocation = replace(base.collocation, degree=degree)
    tr = Transcription(CHIRP, np.zeros(0), replace(base, collocation=collocation))
    return tr, guess_from_samples(tr, 1.0, lambda s: (np.array([1.0 - s, -1.0]), np.zeros(1)))


def test_mapped_multipliers_across_degrees_keep_the_costate(coarse):
    """Degree 3 to 5 on the same intervals: the collocation multipliers over their
    quadrature weights (the costate) are read off the old points; the same
    degree maps to itself (the identity, as without a split)."""
    old = coarse.transcription
    grid = split_grid(old.fractions, np.ones(old.N, dtype=int))
    new = old.on_grid(replace(old.spec.collocation, degree=5))
    lam_x, lam_g = refined_multipliers(old, coarse.multipliers, new, grid)
    assert lam_x.shape == (new.n_w,) and lam_g.shape == new.lbg.shape
    b_old = next(b for b in old.blocks if b.name == "collocation")
    b_new = next(b for b in new.blocks if b.name == "collocation")
    src = coarse.multipliers[1][b_old.start : b_old.start + b_old.size].reshape(old.N, old.d, -1)
    dst = lam_g[b_new.start : b_new.start + b_new.size].reshape(new.N, new.d, -1)
    costate_old = src / old.scheme.W[None, :, None]
    costate_new = dst / new.scheme.W[None, :, None]
    # the last Radau point is the interval's end in both schemes: same costate there
    assert np.allclose(costate_new[:, -1], costate_old[:, -1], rtol=1e-12, atol=1e-14)
    # in between, piecewise-linear interpolation stays within the old values' range
    lo, hi = costate_old.min(axis=1), costate_old.max(axis=1)
    assert np.all(costate_new >= lo[:, None] - 1e-12) and np.all(costate_new <= hi[:, None] + 1e-12)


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


def test_coarse_degree_must_not_exceed_the_declared_degree(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(
        'extends = "kite_flex/ap2_pumping"\n[ocp.collocation]\ndegree = 3\n'
        "[ocp.homotopy]\ncoarse_degree = 4\n"
    )
    with pytest.raises(ProblemError, match=r"p\.toml.*ocp\.homotopy\.coarse_degree.*must not exceed.*3"):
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


def test_control_index_is_checked(tmp_path):
    assert Collocation(intervals=4, control_index=(0, 0, 1, 1)).controls().tolist() == [0, 0, 1, 1]
    assert Collocation(intervals=3).controls().tolist() == [0, 1, 2]
    for bad in [(0, 2, 2), (1, 1, 2), (0, 1), (0, 1, 0)]:
        with pytest.raises(ValueError, match="control_index"):
            Collocation(intervals=3, control_index=bad)
    f = tmp_path / "hold.toml"
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\nhold_controls = "yes"\n')
    with pytest.raises(ProblemError, match=r"hold\.toml.*ocp\.refinement\.hold_controls"):
        lk.load_problem(f)
    f.write_text('extends = "kite_flex/pumping_cycle"\n[ocp.refinement]\nhold_controls = true\n')
    assert lk.load_problem(f).ocp.spec.refinement.hold_controls


def test_shared_decisions_get_the_exact_derivatives(coarse):
    """On a grid whose intervals share decisions, the structured Hessian and Jacobian
    (assembled interval by interval and summed into the shared columns) equal CasADi's
    derivatives of the whole NLP."""
    coll = Collocation(intervals=6, degree=3, grid=(1, 1, 2, 1, 1, 2), control_index=(0, 0, 0, 1, 2, 2))
    tr = coarse.transcription.on_grid(coll)
    n_decisions = tr.n_w - tr.N * tr.nx * (tr.d + 1) - tr.nx
    assert n_decisions == 3 * tr.nv
    rng = np.random.default_rng(5)
    w, lam_g = rng.normal(size=tr.n_w), rng.normal(size=tr.lbg.size)
    p = tr.parameters(0.7, 2.0, rng.normal(size=tr.n_w))
    x, g, f = tr.nlp["x"], tr.nlp["g"], tr.nlp["f"]
    lag = 1.3 * f + ca.dot(ca.DM(lam_g), g)
    exact = ca.Function("h", [x, tr.nlp["p"]], [ca.triu(ca.hessian(lag, x)[0]), ca.jacobian(g, x)])
    h_ad, j_ad = (np.asarray(a) for a in exact(w, p))
    h_structured = np.asarray(tr.structured_hessian()(w, p, 1.3, lam_g))
    np.testing.assert_allclose(h_structured, h_ad, rtol=1e-11, atol=1e-11)
    j_structured = np.asarray(tr.structured_jacobian()(w, p)[1])
    np.testing.assert_allclose(j_structured, j_ad, rtol=1e-12, atol=1e-12)
    # the unpacked decisions repeat within a control interval
    V = tr.unpack(w).V
    assert np.array_equal(V[0], V[2]) and np.array_equal(V[4], V[5]) and not np.array_equal(V[2], V[3])


def test_held_refinement_refines_the_states_and_keeps_the_decisions(coarse):
    """With ``hold_controls`` the split intervals share their parent's decision: the
    grid meets the tolerance, the NLP keeps the coarse grid's 10 decisions, and the
    objective converges (the problem approximated, piecewise-constant controls on the
    10 intervals, stays the same), where refining the controls too changes it by the
    O(h^2) of the control parametrisation."""
    tol = 1e-6
    held = refine(coarse, Refinement(passes=6, tolerance=tol, hold_controls=True))
    tr = held.transcription
    assert held.success and held.interval_errors.max() <= tol, held.stats["refinement"]
    assert tr.N > 20 and tr.control_of[-1] == 9
    assert tr.n_w - tr.N * tr.nx * (tr.d + 1) - tr.nx == 10 * tr.nv
    V = held.nodes.V[:, 0]
    for c in range(10):
        assert np.ptp(V[tr.control_of == c]) == 0.0
    # the whole horizon re-simulates about as well as each interval (a stable problem;
    # 2.4e-6 measured, the interval errors add up)
    assert held.resimulation_error < 10 * tol
    finer = refine(held, Refinement(passes=6, tolerance=tol / 100, hold_controls=True))
    assert finer.success and finer.interval_errors.max() <= tol / 100
    free = refine(coarse, Refinement(passes=6, tolerance=tol))
    change_held = abs(finer.objective / held.objective - 1)
    change_free = abs(free.objective / held.objective - 1)
    # measured: 1.5e-6 held (the discretisation error of the tolerance), 1.2e-2 free
    assert change_held < 1e-5 and change_free > 100 * change_held, (change_held, change_free)
