"""A power curve in continuation branches, serially or in parallel on Dask.

The requested wind speeds are split into consecutive branches (:func:`split_branches`),
each continued by :func:`~laksa_ocp.ocp.power_curve.power_curve` from its own start: a
branch's start is the problem solved as ``optimize`` solves it with the wind set to the
branch's *anchor*. With two branches both are anchored at the problem's own wind speed
(one walks down from it, the other up), so every point is the one the serial curve
computes from the same start, walk for walk. More branches split the longest branch
again: the far part is anchored at its wind speed nearest the problem's, a cold start
at that wind (a start of its own, so its points need not be the serial ones).

Each branch is one task (``laksa_ocp.parallel.map_chunks`` with one branch per chunk):
``--workers N`` runs them on a ``distributed.LocalCluster`` of N processes,
``--scheduler ADDRESS`` on an existing cluster. A worker loads the problem from its
name (nothing CasADi is sent), and sends back each point with its saved solution as
file contents (:class:`PackedSolution`), so a remote worker's solutions reach the
client's output folder.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..checks import ArgumentError
from .power_curve import WIND, CurvePoint, PowerCurve, power_curve, tension_bound

#: the wind speeds of two branches' anchors count as one within this (m/s)
SAME_WIND = 1e-12


@dataclass(frozen=True)
class Branch:
    """Consecutive wind speeds continued from one start, solved at ``anchor``."""

    anchor: float
    winds: tuple[float, ...]


@dataclass(frozen=True)
class CurveTask:
    """What a worker needs: the problem (bundled name or TOML path), the overrides
    common to every branch (SI), the continued parameter and the continuation's
    settings (``options``: keywords of :func:`~laksa_ocp.ocp.power_curve.power_curve`)."""

    problem: str
    sets: tuple[tuple[str, float], ...] = ()
    parameter: str = WIND
    options: tuple[tuple[str, Any], ...] = ()


@dataclass
class PackedSolution:
    """A point's solution as written by :meth:`~laksa_ocp.ocp.solve.OcpSolution.save`:
    the folder's name (``.failed`` when not good) and its files' contents."""

    name: str
    files: dict[str, bytes] = field(default_factory=dict)

    def unpack(self, parent: Path, name: str) -> Path:
        """The files written into ``parent / name``; returns that folder."""
        where = Path(parent) / name
        where.mkdir(parents=True, exist_ok=True)
        for name, data in self.files.items():
            (where / name).write_bytes(data)
        return where


@dataclass
class BranchResult:
    """One branch's points (solutions packed), its start and the CPU it took."""

    branch: Branch
    points: list[CurvePoint]
    start: CurvePoint
    resolve: CurvePoint | None
    cpu_s: float


def split_branches(winds: Sequence[float], design: float, n: int) -> list[Branch]:
    """``winds`` (sorted) in at most ``n`` branches: one (anchored at ``design``) when
    ``n`` is 1; else the winds at and below ``design`` and those above it, both anchored
    at ``design``; further branches each split the branch with most points in two, its
    half away from ``design`` anchored at its own wind nearest ``design``. Empty
    branches are dropped."""
    if n < 1:
        raise ArgumentError("branches", f"expected an integer >= 1, got {n}")
    winds = sorted(float(w) for w in winds)
    if n == 1 or not winds:
        return [Branch(float(design), tuple(winds))]
    down = tuple(w for w in winds if w <= design + SAME_WIND)
    up = tuple(w for w in winds if w > design + SAME_WIND)
    branches = [Branch(float(design), part) for part in (down, up) if part]
    while len(branches) < n:
        k = max(range(len(branches)), key=lambda i: len(branches[i].winds))
        b = branches[k]
        if len(b.winds) < 2:
            break
        half = len(b.winds) // 2
        near, far = (
            (b.winds[half:], b.winds[:half]) if b.winds[-1] <= design else (b.winds[:half], b.winds[half:])
        )
        anchor = min(far, key=lambda w: abs(w - design))
        branches[k : k + 1] = [Branch(b.anchor, near), Branch(anchor, far)]
    return sorted(branches, key=lambda b: b.winds[0])


def _problem_at(task: CurveTask, anchor: float | None = None):
    """The task's problem with its overrides and, if ``anchor`` differs from its value,
    the continued parameter set to ``anchor``."""
    from ..problems import load_problem

    prob = load_problem(task.problem)
    if task.sets:
        prob.parameters = prob.parameters.replace(
            dict(task.sets), source=f"{prob.parameters.source} with --set"
        )
    if task.parameter not in prob.parameters:
        raise KeyError(f"unknown parameter '{task.parameter}'; allowed: {', '.join(prob.parameters)}")
    if anchor is not None and float(prob.parameters[task.parameter]) != anchor:
        prob.parameters = prob.parameters.replace(
            {task.parameter: anchor}, source=f"{prob.parameters.source}, {task.parameter} = {anchor:g}"
        )
    return prob


def pack_solution(pt: CurvePoint) -> PackedSolution | None:
    """The point's solution saved to a temporary folder and read back as bytes (the
    point's ``solution`` is dropped: CasADi objects stay on the worker)."""
    sol, pt.solution = pt.solution, None
    if sol is None:
        return None
    with tempfile.TemporaryDirectory() as tmp:
        where = sol.save(Path(tmp) / "point")
        files = {f.name: f.read_bytes() for f in sorted(where.iterdir()) if f.is_file()}
    return PackedSolution(where.name, files)


def solve_branches(task: CurveTask, branches: Sequence[Branch], *, pack: bool = True) -> list[BranchResult]:
    """Each branch's power curve from its own start (the Dask task; ``pack``: the
    solutions as file contents, see :class:`PackedSolution`)."""
    out = []
    for b in branches:
        c0 = time.process_time()
        prob = _problem_at(task, b.anchor)
        curve = power_curve(prob, list(b.winds), parameter=task.parameter, **dict(task.options))
        if pack:
            for pt in {id(pt): pt for pt in (curve.start, *curve.points)}.values():
                pt.packed = pack_solution(pt)
            if curve.resolve is not None:
                curve.resolve.solution = None  # the start's parametric twin stays here
        out.append(BranchResult(b, curve.points, curve.start, curve.resolve, time.process_time() - c0))
    return out


def branched_power_curve(
    problem: str,
    winds: Sequence[float],
    *,
    branches: int = 2,
    sets: dict[str, float] | None = None,
    parameter: str = WIND,
    workers: int | None = None,
    scheduler: str | None = None,
    **options,
) -> tuple[PowerCurve, list[BranchResult]]:
    """The power curve of ``problem`` (bundled name or TOML path) at ``winds`` in
    ``branches`` continuation branches (:func:`split_branches`), each from its own
    start: on Dask (``workers``: a LocalCluster of that many processes; ``scheduler``:
    an existing cluster) or, with neither, one after the other in this process.

    ``options``: ``max_step``, ``retries``, ``intervals``, ``refine``, ``print_level``
    of :func:`~laksa_ocp.ocp.power_curve.power_curve`. Returns the merged curve (its
    ``start``: the start of the branch anchored at the problem's own wind speed) and
    the branches' results.
    """
    task = CurveTask(
        str(problem), tuple(sorted((sets or {}).items())), parameter, tuple(sorted(options.items()))
    )
    prob = _problem_at(task)
    design = float(prob.parameters[parameter])
    plan = split_branches(winds, design, branches)
    if workers is None and scheduler is None:
        results = solve_branches(task, plan, pack=False)
    else:
        from ..parallel import map_chunks

        parts, _, _ = map_chunks(solve_branches, task, plan, workers=workers, scheduler=scheduler, chunk=1)
        results = [r for part in parts for r in part]
    points = sorted((pt for r in results for pt in r.points), key=lambda pt: pt.wind)
    home = next((r for r in results if abs(r.branch.anchor - design) <= SAME_WIND), results[0])
    curve = PowerCurve(prob.name, parameter, points, home.start, tension_bound(prob), home.resolve)
    return curve, results
