"""Mesh refinement by re-simulation.

A collocation solution is checked by integrating every interval from its own node with
CVODES (:func:`~laksa_ocp.ocp.solve.resimulate` with ``restart=True``): the relative
mismatch at the interval's end is a direct measure of the local discretisation error.
:func:`refine` splits the intervals whose mismatch exceeds the tolerance into equal
parts and solves again on the finer grid, warm-started from the previous solution:

- the states at the new nodes are the previous collocation polynomials evaluated there,
  the decisions those of the parent interval (piecewise constant, so the control
  history is unchanged at the start);
- the multipliers are mapped too (collocation multipliers approximate the costate times
  the quadrature weight, bound multipliers scale with the interval length), so IPOPT
  starts near the new optimum with a small barrier parameter instead of re-centring.

With ``hold_controls`` the parts of a split interval share its decisions
(:attr:`~laksa_ocp.ocp.spec.Collocation.control_index`): only the state grid is refined,
the control parametrisation stays the declared one, so the passes converge to the
optimum of the declared problem with the dynamics resolved, instead of moving to a new
optimum with more control freedom (on the AP2 benchmark, refining the controls too
jumped between local optima; holding them moved the power by 0.3 %). The mismatch is
then largest just after the decisions jump, at the start of a control interval, where
the fast modes they excite decay; such intervals are split into parts that double in
length from the jump, the others into equal parts.

Every existing interval boundary is kept, so waypoints stay where they were. The number
of parts ``m`` of an interval with mismatch ``e`` assumes the mismatch falls as ``h^2``
(the lowest order measured on the bundled problems, where fast modes of the kite are
not resolved by the coarse intervals): ``m = ceil(sqrt(e / tolerance))``, within
``[2, max_split]``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from ..interrupts import raise_if_interrupted
from .collocation import Guess, Transcription
from .layout import pack
from .solve import OcpSolution, integrator_options, interval_dae, resimulate, solve
from .spec import Refinement

log = logging.getLogger(__name__)

#: order assumed for the decay of the interval mismatch with the interval length
ASSUMED_ORDER = 2.0


@dataclass(frozen=True)
class SplitGrid:
    """A grid whose intervals subdivide those of a parent grid.

    Attributes
    ----------
    fractions
        Lengths of the new intervals as fractions of the horizon.
    parent
        Index of the parent interval of each new interval.
    start, end
        Where each new interval starts and ends within its parent, in ``[0, 1]``.
    """

    fractions: np.ndarray
    parent: np.ndarray
    start: np.ndarray
    end: np.ndarray


def split_counts(
    errors: np.ndarray,
    tolerance: float,
    max_split: int,
    graded: np.ndarray | None = None,
    target: float = 1.0,
) -> np.ndarray:
    """Parts to split each interval into: 1 where ``errors <= tolerance``, else enough
    for the (shortest) part to reach ``target * tolerance`` if the mismatch falls as
    ``h^ASSUMED_ORDER``, within ``[2, max_split]``: ``ceil(r)`` equal parts, or for a
    ``graded`` interval (see :func:`split_grid`) ``ceil(log2(r + 1))`` graded ones, with
    ``r = (e / (target * tolerance)) ** (1 / ASSUMED_ORDER)``."""
    e = np.asarray(errors, float)
    aim = target * tolerance
    r = (np.maximum(e, aim) / aim) ** (1.0 / ASSUMED_ORDER)
    need = np.ceil(r - 1e-12)
    if graded is not None:
        need = np.where(graded, np.ceil(np.log2(r + 1.0) - 1e-12), need)
    m = np.clip(need, 2, max_split).astype(int)
    return np.where(e > tolerance, m, 1)


def split_grid(fractions: np.ndarray, counts: np.ndarray, graded: np.ndarray | None = None) -> SplitGrid:
    """Split interval ``k`` of ``fractions`` into ``counts[k]`` parts: equal ones, or
    where ``graded[k]`` parts doubling in length from the interval's start (edges at
    ``(2^i - 1) / (2^m - 1)``), short where a decision jumps and the fast modes it
    excites decay."""
    fr, par, a, b = [], [], [], []
    for k, (f, m) in enumerate(zip(fractions, counts, strict=True)):
        m = int(m)
        if graded is not None and graded[k] and m > 1:
            edges = (2.0 ** np.arange(m + 1) - 1.0) / (2.0**m - 1.0)
        else:
            edges = np.arange(m + 1) / m
        for i in range(m):
            fr.append(f * (edges[i + 1] - edges[i]))
            par.append(k)
            a.append(edges[i])
            b.append(edges[i + 1])
    return SplitGrid(np.asarray(fr), np.asarray(par, dtype=int), np.asarray(a), np.asarray(b))


def control_starts(tr: Transcription) -> np.ndarray:
    """Whether each interval of ``tr`` starts a control interval (where the
    piecewise-constant decisions jump)."""
    c = tr.control_of
    return np.concatenate([[True], c[1:] != c[:-1]])


def refined_guess(old: Transcription, nodes: Guess, new: Transcription, grid: SplitGrid) -> Guess:
    """Node values on ``new`` (a split of ``old``): the old collocation polynomials at
    the new nodes, the parent's decisions."""
    pts = new.scheme.points
    X = np.zeros((new.N, new.nx, new.d + 1))
    for q, k in enumerate(grid.parent):
        for j in range(new.d + 1):
            s = grid.start[q] + (grid.end[q] - grid.start[q]) * pts[j]
            X[q, :, j] = nodes.X[k] @ old.scheme.basis_at(s)
    V = nodes.V[grid.parent] if old.nv else np.zeros((new.N, 0))
    return Guess(X=X, XN=nodes.XN.copy(), V=V, T=nodes.T)


def integrated_guess(
    old: Transcription,
    nodes: Guess,
    new: Transcription,
    grid: SplitGrid,
    *,
    whole_horizon: bool = False,
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> Guess:
    """Node values on ``new`` (a split of ``old``) integrated with CVODES under the
    parent's decisions, instead of read off the old collocation polynomials.

    Each parent interval is integrated from its own node (``whole_horizon=False``: the
    new grid's states jump only at the old boundaries, by the old interval mismatch), or
    the whole horizon from the first node (``True``: continuous, the mismatch gathered
    at the end, in the periodicity). Either way the new collocation equations start
    nearly satisfied where an interpolated guess violates them by the old grid's
    unresolved dynamics. The end node is the integrated end with ``whole_horizon``,
    else the old end node. Raises ``RuntimeError`` if CVODES fails.
    """
    dae = interval_dae(old)
    opts = integrator_options(rtol, atol)
    pts = new.scheme.points
    starts = nodes.T * np.concatenate([[0.0], np.cumsum(old.fractions)[:-1]])
    X = np.zeros((new.N, new.nx, new.d + 1))
    xk = nodes.X[0, :, 0].copy()
    for k in range(old.N):
        hk = float(nodes.T * old.fractions[k])
        mine = np.flatnonzero(grid.parent == k)
        s = grid.start[mine, None] + (grid.end[mine] - grid.start[mine])[:, None] * pts[None, :]
        x0 = xk if whole_horizon else nodes.X[k, :, 0]
        times = np.unique(np.concatenate([s.ravel(), [1.0]]))
        later = times[times > 0.0]
        f = ca.integrator("refine_guess", "cvodes", dae, 0.0, (hk * later).tolist(), opts)
        xs = np.asarray(f(x0=x0, p=np.append(nodes.V[k], starts[k]))["xf"]).reshape(old.nx, -1)
        table = np.column_stack([x0, xs]) if later.size < times.size else xs
        for row, q in enumerate(mine):
            X[q] = table[:, np.searchsorted(times, s[row])]
        xk = table[:, -1]
    V = nodes.V[grid.parent] if old.nv else np.zeros((new.N, 0))
    XN = xk if whole_horizon else nodes.XN.copy()
    return Guess(X=X, XN=XN, V=V, T=nodes.T)


def _interp_points(values: np.ndarray, at: np.ndarray, s: float) -> np.ndarray:
    """Piecewise-linear interpolation of ``values`` (points x n) given at ``at``,
    held constant outside (keeps the signs of bound multipliers)."""
    return np.array([np.interp(s, at, values[:, i]) for i in range(values.shape[1])])


def refined_multipliers(
    old: Transcription,
    multipliers: tuple[np.ndarray, np.ndarray],
    new: Transcription,
    grid: SplitGrid,
) -> tuple[np.ndarray, np.ndarray]:
    """IPOPT's ``(lam_x, lam_g)`` of ``old`` mapped to ``new`` (a split of ``old``).

    Collocation multipliers divided by their quadrature weight are interpolated over the
    parent's points (they approximate the costate); multipliers of bounds on nodes and
    outputs are interpolated and scaled by the part's share of its parent (they scale
    with the interval length), those of decisions divided by the number of control intervals
    the parent's is split into; continuity multipliers are interpolated between
    the parent's ends; the others are copied.
    """
    lam_x, lam_g = (np.asarray(a, float).ravel() for a in multipliers)
    d, nx, pts, W = new.d, new.nx, new.scheme.points, new.scheme.W
    # the parent's values sit at its own collocation points (another degree than the
    # new grid's when the degree is raised, see :func:`solve_split`)
    d_old, pts_old, W_old = old.d, old.scheme.points, old.scheme.W
    W_share = (d_old + 1) / (d + 1)  # a node bound's share among more (or fewer) nodes
    length = grid.end - grid.start  # of each new interval, as a fraction of its parent's
    s_nodes = lambda q: grid.start[q] + (grid.end[q] - grid.start[q]) * pts  # noqa: E731

    out_x = np.zeros(new.n_w)
    if new.T_index is not None:
        out_x[new.T_index] = lam_x[old.T_index]
    out_x[new.XN_index] = lam_x[old.XN_index]
    # a decision's bound multiplier is shared among the control intervals made of its own
    old_group = old.control_of[grid.parent]
    shares = np.array([len(set(new.control_of[old_group == g])) for g in range(old_group.max() + 1)])
    for q, k in enumerate(grid.parent):
        parent = lam_x[old.X_index[k]].T  # (d_old + 1, nx)
        for j, s in enumerate(s_nodes(q)):
            out_x[new.X_index[q][:, j]] = _interp_points(parent, pts_old, s) * length[q] * W_share
        if new.nv:
            out_x[new.V_index[q]] = lam_x[old.V_index[k]] / shares[old_group[q]]

    old_blocks = {b.name: b for b in old.blocks}
    out_g = np.zeros(new.lbg.size)
    for b in new.blocks:
        ob = old_blocks[b.name]
        src = lam_g[ob.start : ob.start + ob.size]
        dst = out_g[b.start : b.start + b.size]
        if b.name == "collocation":
            src = src.reshape(old.N, d_old, nx) / W_old[None, :, None]
            for q, k in enumerate(grid.parent):
                for j, s in enumerate(s_nodes(q)[1:]):
                    costate = _interp_points(src[k], pts_old[1:], s)
                    dst[(q * d + j) * nx : (q * d + j + 1) * nx] = W[j] * costate
        elif b.name == "continuity":
            src = src.reshape(old.N, nx)
            for q, k in enumerate(grid.parent):
                left = src[k - 1] if k > 0 else src[k]
                e = grid.end[q]
                dst[q * nx : (q + 1) * nx] = src[k] if e >= 1.0 else (1 - e) * left + e * src[k]
        elif b.name == "output_bounds":
            nb = new.n_bounded
            src = src.reshape(old.N, d_old, nb) / W_old[None, :, None]
            for q, k in enumerate(grid.parent):
                for j, s in enumerate(s_nodes(q)[1:]):
                    vals = W[j] * _interp_points(src[k], pts_old[1:], s) * length[q]
                    dst[(q * d + j) * nb : (q * d + j + 1) * nb] = vals
        else:
            if ob.size != b.size:
                raise ValueError(f"constraint block {b.name!r} changed size under refinement")
            dst[:] = src
    return out_x, out_g


def refine(solution: OcpSolution, refinement: Refinement | None = None) -> OcpSolution:
    """Refine the grid of ``solution`` (an :class:`~laksa_ocp.ocp.solve.OcpSolution`)
    until every interval re-simulates within the tolerance.

    Parameters
    ----------
    solution
        A solved problem (with its ``transcription``, ``interval_errors`` and
        ``multipliers``).
    refinement
        Settings (default: the transcription's ``spec.refinement``).

    Returns
    -------
    OcpSolution
        The solution on the finest grid that converged. Its ``stats["refinement"]``
        lists every pass (intervals, interval mismatch, iterations, solve time, status,
        and why the refinement stopped); iterations and times add up over the passes,
        and ``stats["stages"]`` lists the IPOPT runs of every pass (with ``intervals``).
        A pass that fails keeps the previous solution (with a warning), never a failed
        iterate.
    """
    tr = solution.transcription
    if tr is None:
        raise ValueError("refine needs a solution that carries its transcription")
    ref = refinement or tr.spec.refinement
    sol = solution
    history = [_pass_record(sol, tr)]
    reason = f"{ref.passes} passes done"
    totals = {k: float(sol.stats.get(k, 0.0)) for k in ("build_s", "solve_s", "iterations")}
    stages = _stages(sol, tr)
    for n in range(1, ref.passes + 1):
        errors = sol.interval_errors
        if errors is None or not np.all(np.isfinite(errors)):
            reason = "no interval mismatch to refine by (re-simulation failed or not run)"
            break
        if errors.max() <= ref.tolerance:
            reason = f"every interval within {ref.tolerance:g}"
            break
        graded = control_starts(tr) if ref.hold_controls else None
        counts = split_counts(errors, ref.tolerance, ref.max_split, graded, ref.split_target)
        if counts.sum() > ref.max_intervals:
            reason = f"the next grid ({counts.sum()} intervals) exceeds max_intervals = {ref.max_intervals}"
            log.warning("refinement stopped: %s", reason)
            break
        tries = solve_split(
            sol, counts, hold_controls=ref.hold_controls, graded=graded, whole_horizon=False, guess=ref.guess
        )
        for extra in tries[:-1]:
            history.append(_pass_record(extra, extra.transcription))
            stages += _stages(extra, extra.transcription, n)
            _accumulate(totals, extra)
        new = tries[-1]
        new_tr = new.transcription
        history.append(_pass_record(new, new_tr))
        stages += _stages(new, new_tr, n)
        _accumulate(totals, new)
        if not new.success:
            reason = f"the solve on {new_tr.N} intervals failed ({new.status}); kept {tr.N} intervals"
            log.warning("refinement stopped: %s", reason)
            break
        sol, tr = new, new_tr
    else:
        if sol.interval_errors is not None and sol.interval_errors.max() <= ref.tolerance:
            reason = f"every interval within {ref.tolerance:g}"
    if sol is not solution:  # the passes re-simulated interval by interval only
        sol = replace(sol, resimulation_error=_whole_horizon_error(sol))
    record = {"passes": history, "stopped": reason, "tolerance": ref.tolerance}
    # what the declared grid's solve recorded of its own start stays on the result
    carried = {k: solution.stats[k] for k in ("coarse_start",) if k in solution.stats}
    return _with_totals(sol, totals, stages, solution.problem, refinement=record, **carried)


def solve_split(
    solution: OcpSolution,
    counts: np.ndarray,
    *,
    uniform: bool = False,
    hold_controls: bool = False,
    graded: np.ndarray | None = None,
    whole_horizon: bool = True,
    guess: str = "polynomials",
    degree: int | None = None,
) -> list[OcpSolution]:
    """Solve ``solution``'s problem again with interval ``k`` split into ``counts[k]``
    equal parts, warm-started from the mapped solution and multipliers.

    If that warm start fails, the problem is solved again from the mapped solution
    through the declared homotopy. Returns every solve made (the last one is the
    result). ``uniform``: the split grid is declared uniform (``grid = None``), as when
    a uniform coarse grid is split evenly. ``hold_controls``: the parts of an interval
    share its decisions (:attr:`~laksa_ocp.ocp.spec.Collocation.control_index`);
    ``graded``: the intervals split into parts graded from their start
    (:func:`split_grid`). ``degree``: the new grid's collocation degree (default: the
    old one's; the old polynomials and multipliers are read at the new points).
    ``whole_horizon``: re-simulate the solutions over the whole
    horizon too, not only interval by interval. ``guess``: the new grid's start, as
    :attr:`~laksa_ocp.ocp.spec.Refinement.guess` (if CVODES fails to integrate it, the
    polynomials, with a warning).
    """
    tr = solution.transcription
    grid = split_grid(tr.fractions, counts, graded)
    fractions = None if uniform else tuple(grid.fractions)
    controls = tuple(int(c) for c in tr.control_of[grid.parent]) if hold_controls else None
    collocation = replace(
        tr.spec.collocation,
        intervals=len(grid.fractions),
        grid=fractions,
        control_index=controls,
        degree=degree or tr.d,
    )
    new_tr = tr.on_grid(collocation)
    start = refined_guess(tr, solution.nodes, new_tr, grid)
    if guess != "polynomials":
        try:
            start = integrated_guess(tr, solution.nodes, new_tr, grid, whole_horizon=guess == "horizon")
        except RuntimeError as exc:
            raise_if_interrupted(exc)
            log.warning(
                "the %s guess could not be integrated (%s); starting from the polynomials", guess, exc
            )
    lam = None
    if solution.multipliers is not None:
        lam = refined_multipliers(tr, solution.multipliers, new_tr, grid)
    check = True if whole_horizon else "intervals"
    out = tightened_solves(new_tr, start, lam, check) if guess != "polynomials" else []
    if out and out[-1].success:
        return out
    out.append(solve(new_tr, start, multipliers=lam, resimulation=check))
    if not out[-1].success and lam is not None:
        log.warning(
            "warm start on %d intervals failed (%s); solving again from the homotopy",
            new_tr.N,
            out[-1].status,
        )
        out.append(solve(new_tr, start, resimulation=check))
    return out


#: fractions of an integrated guess's excess over the variable bounds left to the
#: successive solves of :func:`tightened_solves` (the last: the declared bounds)
TIGHTENING = (1.0, 0.75, 0.5, 0.25, 0.0)


def bound_excess(tr: Transcription, guess: Guess) -> tuple[np.ndarray, np.ndarray]:
    """How far ``guess`` lies below the lower and above the upper variable bounds of
    ``tr`` (two arrays over the NLP vector, zero where within)."""
    w = pack(tr, guess, clip=False)
    return np.maximum(tr.lbw - w, 0.0), np.maximum(w - tr.ubw, 0.0)


@contextmanager
def widened_bounds(tr: Transcription, below: np.ndarray, above: np.ndarray) -> Iterator[None]:
    """``tr``'s variable bounds moved out by ``below`` and ``above`` while in the block."""
    lbw, ubw = tr.lbw, tr.ubw
    tr.lbw, tr.ubw = lbw - below, ubw + above
    try:
        yield
    finally:
        tr.lbw, tr.ubw = lbw, ubw


def tightened_solves(
    tr: Transcription,
    start: Guess,
    multipliers: tuple[np.ndarray, np.ndarray] | None,
    resimulation: bool | str,
) -> list[OcpSolution]:
    """Solves of ``tr`` from an integrated ``start`` that leaves the variable bounds.

    Clipping such a start into the bounds breaks its consistency with the dynamics: a
    length ratio moved by 1e-4 slackens a stiff tether segment, whose tension bound then
    has no gradient, and IPOPT falls into restoration. So the first solve widens each
    bound to the start, and the next ones pull it back in steps (:data:`TIGHTENING`),
    each warm-started from the last; the final one has the declared bounds. Returns
    every solve made (only the last re-simulated); an empty list if ``start`` is within
    the bounds, and the solves up to the first failure otherwise.
    """
    below, above = bound_excess(tr, start)
    if not (below.any() or above.any()):
        return []
    log.info(
        "the integrated start leaves the bounds by up to %.2e; tightening in %d solves",
        max(below.max(), above.max()),
        len(TIGHTENING),
    )
    out: list[OcpSolution] = []
    for a in TIGHTENING:
        with widened_bounds(tr, a * below, a * above):
            sol = solve(tr, start, multipliers=multipliers, resimulation=resimulation if a == 0 else False)
        out.append(sol)
        if not sol.success:
            log.warning("solve with the bounds widened by %g of the excess failed (%s)", a, sol.status)
            break
        start, multipliers = sol.nodes, sol.multipliers
    return out


def grid_continuation(coarse: OcpSolution, factor: int, degrees: tuple[int, ...] = ()) -> OcpSolution:
    """Continue a solution on a uniform coarse grid to the grid with every interval
    split into ``factor`` parts (warm-started, see :func:`solve_split`), then through
    the collocation ``degrees`` in turn on that grid (each solve warm-started from the
    previous one; stopped at the first that fails).

    Returns the last solution; its statistics add the coarse solve's (iterations, build
    and solve times, the stages labelled with their grids) and ``stats["coarse_start"]``
    records the coarse optimum.
    """
    counts = np.full(coarse.transcription.N, int(factor))
    # the solves before the last are steps on the way: checked interval by interval only
    tries = solve_split(coarse, counts, uniform=True, whole_horizon=not degrees)
    for n, d in enumerate(degrees):
        if not tries[-1].success:
            break
        last = n == len(degrees) - 1
        ones = np.ones(tries[-1].transcription.N, int)
        tries += solve_split(tries[-1], ones, uniform=True, degree=d, whole_horizon=last)
    fine = tries[-1]
    totals = {k: float(coarse.stats.get(k, 0.0)) for k in ("build_s", "solve_s", "iterations")}
    stages = _stages(coarse, coarse.transcription)
    for t in tries:
        _accumulate(totals, t)
        stages += _stages(t, t.transcription)
    return _with_totals(
        fine, totals, stages, coarse.problem, coarse_start=_pass_record(coarse, coarse.transcription)
    )


def _with_totals(
    sol: OcpSolution, totals: dict[str, float], stages: list, problem: str, **record: Any
) -> OcpSolution:
    """A copy of ``sol`` whose statistics add up several solves (build and solve times,
    iterations, every IPOPT run in ``stages``) and carry ``record``."""
    stats = dict(sol.stats)
    stats.update(
        build_s=totals["build_s"],
        solve_s=totals["solve_s"],
        iterations=int(totals["iterations"]),
        stages=stages,
        **record,
    )
    return replace(sol, stats=stats, problem=problem)


def _whole_horizon_error(sol: OcpSolution) -> float:
    """``sol``'s mismatch flying its whole horizon open loop (``inf`` if CVODES fails)."""
    try:
        return resimulate(sol.transcription, sol.nodes)[0]
    except RuntimeError as exc:
        raise_if_interrupted(exc)
        return float("inf")


def _pass_record(sol: OcpSolution, tr: Transcription) -> dict[str, Any]:
    return {
        "intervals": tr.N,
        "interval_error": float(sol.interval_error),
        "iterations": int(sol.stats.get("iterations", -1)),
        "solve_s": float(sol.stats.get("solve_s", math.nan)),
        "status": sol.status,
        "objective": float(sol.objective),
        "period_s": float(sol.period),
    }


def _stages(sol: OcpSolution, tr: Transcription, refinement_pass: int = 0) -> list[dict[str, Any]]:
    """The IPOPT runs of one solve, labelled with the grid and the refinement pass
    (0: the solve on the declared grid), unless already labelled (a coarse start's)."""
    return [{"intervals": tr.N, "pass": refinement_pass, **st} for st in sol.stats.get("stages", [])]


def _accumulate(totals: dict[str, float], sol: OcpSolution) -> None:
    for k in totals:
        totals[k] += float(sol.stats.get(k, 0.0))
