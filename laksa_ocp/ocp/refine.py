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

Every existing interval boundary is kept, so waypoints stay where they were. The number
of parts ``m`` of an interval with mismatch ``e`` assumes the mismatch falls as ``h^2``
(the lowest order measured on the bundled problems, where fast modes of the kite are
not resolved by the coarse intervals): ``m = ceil(sqrt(e / tolerance))``, within
``[2, max_split]``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .collocation import Guess, Transcription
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

    @property
    def parts(self) -> np.ndarray:
        """Number of parts of each new interval's parent."""
        return np.bincount(self.parent)[self.parent]


def split_counts(errors: np.ndarray, tolerance: float, max_split: int) -> np.ndarray:
    """Parts to split each interval into: 1 where ``errors <= tolerance``, else
    ``ceil((e / tolerance) ** (1 / ASSUMED_ORDER))`` within ``[2, max_split]``."""
    e = np.asarray(errors, float)
    need = np.ceil((np.maximum(e, tolerance) / tolerance) ** (1.0 / ASSUMED_ORDER))
    m = np.clip(need, 2, max_split).astype(int)
    return np.where(e > tolerance, m, 1)


def split_grid(fractions: np.ndarray, counts: np.ndarray) -> SplitGrid:
    """Split interval ``k`` of ``fractions`` into ``counts[k]`` equal parts."""
    fr, par, a, b = [], [], [], []
    for k, (f, m) in enumerate(zip(fractions, counts, strict=True)):
        for i in range(int(m)):
            fr.append(f / m)
            par.append(k)
            a.append(i / m)
            b.append((i + 1) / m)
    return SplitGrid(np.asarray(fr), np.asarray(par, dtype=int), np.asarray(a), np.asarray(b))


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
    parent's points (they approximate the costate); multipliers of bounds on nodes,
    decisions and outputs are interpolated and divided by the number of parts (they
    scale with the interval length); continuity multipliers are interpolated between
    the parent's ends; the others are copied.
    """
    lam_x, lam_g = (np.asarray(a, float).ravel() for a in multipliers)
    d, nx, pts, W = new.d, new.nx, new.scheme.points, new.scheme.W
    parts = grid.parts
    s_nodes = lambda q: grid.start[q] + (grid.end[q] - grid.start[q]) * pts  # noqa: E731

    out_x = np.zeros(new.n_w)
    if new.T_index is not None:
        out_x[new.T_index] = lam_x[old.T_index]
    out_x[new.XN_index] = lam_x[old.XN_index]
    for q, k in enumerate(grid.parent):
        parent = lam_x[old.X_index[k]].T  # (d + 1, nx)
        for j, s in enumerate(s_nodes(q)):
            out_x[new.X_index[q][:, j]] = _interp_points(parent, pts, s) / parts[q]
        if new.nv:
            out_x[new.V_index[q]] = lam_x[old.V_index[k]] / parts[q]

    old_blocks = {b.name: b for b in old.blocks}
    out_g = np.zeros(new.lbg.size)
    for b in new.blocks:
        ob = old_blocks[b.name]
        src = lam_g[ob.start : ob.start + ob.size]
        dst = out_g[b.start : b.start + b.size]
        if b.name == "collocation":
            src = src.reshape(old.N, d, nx) / W[None, :, None]
            for q, k in enumerate(grid.parent):
                for j, s in enumerate(s_nodes(q)[1:]):
                    dst[(q * d + j) * nx : (q * d + j + 1) * nx] = W[j] * _interp_points(src[k], pts[1:], s)
        elif b.name == "continuity":
            src = src.reshape(old.N, nx)
            for q, k in enumerate(grid.parent):
                left = src[k - 1] if k > 0 else src[k]
                e = grid.end[q]
                dst[q * nx : (q + 1) * nx] = src[k] if e >= 1.0 else (1 - e) * left + e * src[k]
        elif b.name == "output_bounds":
            nb = new.n_bounded
            src = src.reshape(old.N, d, nb) / W[None, :, None]
            for q, k in enumerate(grid.parent):
                for j, s in enumerate(s_nodes(q)[1:]):
                    vals = W[j] * _interp_points(src[k], pts[1:], s) / parts[q]
                    dst[(q * d + j) * nb : (q * d + j + 1) * nb] = vals
        else:
            if ob.size != b.size:
                raise ValueError(f"constraint block {b.name!r} changed size under refinement")
            dst[:] = src
    return out_x, out_g


def refine(solution: Any, refinement: Refinement | None = None) -> Any:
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
        counts = split_counts(errors, ref.tolerance, ref.max_split)
        if counts.sum() > ref.max_intervals:
            reason = f"the next grid ({counts.sum()} intervals) exceeds max_intervals = {ref.max_intervals}"
            log.warning("refinement stopped: %s", reason)
            break
        tries = solve_split(sol, counts)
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
    record = {"passes": history, "stopped": reason, "tolerance": ref.tolerance}
    return _with_totals(sol, totals, stages, solution.problem, refinement=record)


def solve_split(solution: Any, counts: np.ndarray, *, uniform: bool = False) -> list[Any]:
    """Solve ``solution``'s problem again with interval ``k`` split into ``counts[k]``
    equal parts, warm-started from the mapped solution and multipliers.

    If that warm start fails, the problem is solved again from the mapped solution
    through the declared homotopy. Returns every solve made (the last one is the
    result). ``uniform``: the split grid is declared uniform (``grid = None``), as when
    a uniform coarse grid is split evenly.
    """
    from .solve import solve

    tr = solution.transcription
    grid = split_grid(tr.fractions, counts)
    fractions = None if uniform else tuple(grid.fractions)
    new_tr = tr.on_grid(replace(tr.spec.collocation, intervals=len(grid.fractions), grid=fractions))
    guess = refined_guess(tr, solution.nodes, new_tr, grid)
    lam = None
    if solution.multipliers is not None:
        lam = refined_multipliers(tr, solution.multipliers, new_tr, grid)
    out = [solve(new_tr, guess, multipliers=lam)]
    if not out[-1].success and lam is not None:
        log.warning(
            "warm start on %d intervals failed (%s); solving again from the homotopy",
            new_tr.N,
            out[-1].status,
        )
        out.append(solve(new_tr, guess))
    return out


def grid_continuation(coarse: Any, factor: int) -> Any:
    """Continue a solution on a uniform coarse grid to the grid with every interval
    split into ``factor`` parts (warm-started, see :func:`solve_split`).

    Returns the fine solution; its statistics add the coarse solve's (iterations, build
    and solve times, the stages labelled with their grids) and ``stats["coarse_start"]``
    records the coarse optimum.
    """
    tries = solve_split(coarse, np.full(coarse.transcription.N, int(factor)), uniform=True)
    fine = tries[-1]
    totals = {k: float(coarse.stats.get(k, 0.0)) for k in ("build_s", "solve_s", "iterations")}
    stages = _stages(coarse, coarse.transcription)
    for t in tries:
        _accumulate(totals, t)
        stages += _stages(t, t.transcription)
    return _with_totals(
        fine, totals, stages, coarse.problem, coarse_start=_pass_record(coarse, coarse.transcription)
    )


def _with_totals(sol: Any, totals: dict[str, float], stages: list, problem: str, **record: Any) -> Any:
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


def _pass_record(sol: Any, tr: Transcription) -> dict[str, Any]:
    return {
        "intervals": tr.N,
        "interval_error": float(sol.interval_error),
        "iterations": int(sol.stats.get("iterations", -1)),
        "solve_s": float(sol.stats.get("solve_s", math.nan)),
        "status": sol.status,
        "objective": float(sol.objective),
    }


def _stages(sol: Any, tr: Transcription, refinement_pass: int = 0) -> list[dict[str, Any]]:
    """The IPOPT runs of one solve, labelled with the grid and the refinement pass
    (0: the solve on the declared grid)."""
    return [{**st, "intervals": tr.N, "pass": refinement_pass} for st in sol.stats.get("stages", [])]


def _accumulate(totals: dict[str, float], sol: Any) -> None:
    for k in totals:
        totals[k] += float(sol.stats.get(k, 0.0))
