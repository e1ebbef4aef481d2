"""Equilibria and their linear stability over a grid of parameter values, serial or on Dask.

``laksa-ocp equilibria PROBLEM --grid environment.wind_speed=6:12:4 --grid ... [--workers N
| --scheduler ADDRESS] --out grid.csv`` solves the problem's equilibrium
(:meth:`laksa_ocp.problems.Problem.equilibrium`, from the model's trim guess at every point,
so a point does not depend on the order the points are solved in) at every combination of
the axes' values and writes one CSV row a point: the parameters, whether the trim
converged, the equilibrium's scalar outputs (SI), the eigenvalue with the largest real
part (dimensionless, per unit of tau) and a stable flag. On Dask
(:func:`laksa_ocp.parallel.map_chunks`) the problem's name and overrides are sent to each
worker once, the worker builds the problem once, and the rows are those of a serial run.
"""

from __future__ import annotations

import copy
import csv
import io
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from .checks import ArgumentError
from .exceptions import ConvergenceError
from .output import check_output_file, replacing

#: largest number of grid points of one study
MAX_POINTS = 100_000


def grid_axis(text: str) -> tuple[str, list[float]]:
    """``KEY=START:STOP:N`` (``N`` values from ``START`` to ``STOP``, ends included) or
    ``KEY=V1,V2,...``: the parameter's name and its values (SI).

    Raises
    ------
    ArgumentError
        Naming ``--grid`` and the form expected.
    """
    form = "expected KEY=START:STOP:N (N >= 2) or KEY=V1,V2,..."
    if "=" not in text:
        raise ArgumentError("--grid", f"{form}, got {text!r}")
    key, spec = (s.strip() for s in text.split("=", 1))
    try:
        if ":" in spec:
            a, b, n = spec.split(":")
            count = int(n)
            if count < 2:
                raise ValueError
            values = np.linspace(float(a), float(b), count).tolist()
        else:
            values = [float(v) for v in spec.split(",")]
    except ValueError:
        raise ArgumentError(f"--grid {key}", f"{form}, got {spec!r}") from None
    if not key or not values or not all(math.isfinite(v) for v in values):
        raise ArgumentError(f"--grid {key}", f"{form} with finite numbers, got {spec!r}")
    return key, values


def grid_points(axes: Mapping[str, Sequence[float]]) -> list[dict[str, float]]:
    """Every combination of the axes' values (the last axis varies fastest)."""
    names = list(axes)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*axes.values())]


@dataclass
class GridPoint:
    """The equilibrium at one point of the grid.

    Attributes
    ----------
    parameters
        The point's parameter values (SI).
    converged
        Whether the trim converged (the other fields are ``nan`` when not).
    stable
        Every eigenvalue has a negative real part.
    max_real
        The largest real part of the eigenvalues (dimensionless).
    max_real_imag
        The imaginary part of that eigenvalue (dimensionless).
    residual
        Largest right-hand-side entry at the equilibrium (dimensionless).
    outputs
        The equilibrium's scalar outputs (SI).
    message
        Why the trim failed, if it did.
    """

    parameters: dict[str, float]
    converged: bool
    stable: bool = False
    max_real: float = math.nan
    max_real_imag: float = math.nan
    residual: float = math.nan
    outputs: dict[str, float] = field(default_factory=dict)
    message: str = ""


@dataclass(frozen=True)
class GridTask:
    """What a worker needs: the problem (bundled name or TOML path) and the parameter
    overrides common to every point (SI)."""

    problem: str
    sets: tuple[tuple[str, float], ...] = ()


@lru_cache(maxsize=4)
def _problem(task: GridTask):
    from .problems import load_problem

    prob = load_problem(task.problem)
    if task.sets:
        prob.parameters = prob.parameters.replace(
            dict(task.sets), source=f"{prob.parameters.source} with --set"
        )
    return prob


def solve_point(task: GridTask, point: Mapping[str, float]) -> GridPoint:
    """The equilibrium at ``point`` (a failed trim is a row with its reason)."""
    base = _problem(task)
    prob = copy.copy(base)
    prob.parameters = base.parameters.replace(dict(point), source=f"{base.parameters.source} at a grid point")
    try:
        eq = prob.equilibrium()
    except ConvergenceError as exc:
        return GridPoint(dict(point), False, message=str(exc).splitlines()[0])
    lam = np.asarray(eq.eigenvalues, complex)
    k = int(np.argmax(lam.real)) if lam.size else 0
    outputs = {}
    for name, value in eq.outputs.items():
        v = np.asarray(value, float)
        if v.size == 1:
            outputs[name] = float(v.ravel()[0])
    return GridPoint(
        parameters=dict(point),
        converged=True,
        stable=eq.stable,
        max_real=float(lam[k].real) if lam.size else math.nan,
        max_real_imag=float(lam[k].imag) if lam.size else math.nan,
        residual=float(eq.residual),
        outputs=outputs,
    )


def solve_points(task: GridTask, points: Sequence[Mapping[str, float]]) -> list[GridPoint]:
    """Several points (one task of a parallel study)."""
    return [solve_point(task, pt) for pt in points]


@dataclass
class EquilibriumGrid:
    """The equilibria of a grid, in grid order.

    Attributes
    ----------
    problem
        The problem's name.
    names
        The grid's parameters.
    points
        One :class:`GridPoint` a grid point.
    workers
        Number of Dask workers (0: serial).
    """

    problem: str
    names: list[str]
    points: list[GridPoint]
    workers: int = 0

    @property
    def output_names(self) -> list[str]:
        """The scalar outputs of the converged points, in the model's order."""
        seen: dict[str, None] = {}
        for pt in self.points:
            seen.update(dict.fromkeys(pt.outputs))
        return list(seen)

    def csv_text(self) -> str:
        """One row a point: the parameters, converged, stable, the largest real part of
        the eigenvalues and its imaginary part, residual, the outputs, message."""
        outputs = self.output_names
        buffer = io.StringIO(newline="")
        w = csv.writer(buffer)
        w.writerow([*self.names, "converged", "stable", "max_real_eigenvalue", "max_real_eigenvalue_imag",
                    "residual", *outputs, "message"])  # fmt: skip
        for pt in self.points:
            w.writerow(
                [*(repr(pt.parameters[n]) for n in self.names), int(pt.converged), int(pt.stable),
                 repr(pt.max_real), repr(pt.max_real_imag), repr(pt.residual),
                 *(repr(pt.outputs.get(o, math.nan)) for o in outputs), pt.message]
            )  # fmt: skip
        return buffer.getvalue()

    def write(self, path: str | Path) -> Path:
        """Write the CSV to ``path`` (a temporary file beside it renamed into place: a
        failure leaves the previous file, never a partial one)."""
        path = check_output_file(path)
        text = self.csv_text()
        path.parent.mkdir(parents=True, exist_ok=True)
        with replacing(path, "wb") as fh:
            fh.write(text.encode())
        return path


def equilibrium_grid(
    problem: str | Path,
    axes: Mapping[str, Sequence[float]],
    *,
    sets: Mapping[str, float] | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    chunk: int | None = None,
) -> EquilibriumGrid:
    """Equilibria and their stability at every combination of the axes' values.

    Parameters
    ----------
    problem
        Bundled problem name or TOML path.
    axes
        Values (SI) of each grid parameter.
    sets
        Overrides (SI) common to every point.
    workers, scheduler
        Run on a Dask ``LocalCluster`` of ``workers`` processes or on the cluster at
        ``scheduler`` (default: serially in this process).
    chunk
        Points per Dask task (default: about four tasks per worker).

    Raises
    ------
    ArgumentError
        An empty axis, too many points, or a parameter the problem's model does not have.
    """
    if not axes or any(len(v) == 0 for v in axes.values()):
        raise ArgumentError("--grid", "give at least one parameter with at least one value")
    points = grid_points(axes)
    if len(points) > MAX_POINTS:
        raise ArgumentError("--grid", f"{len(points)} points; at most {MAX_POINTS}")
    task = GridTask(str(problem), tuple(sorted((sets or {}).items())))
    prob = _problem(task)
    unknown = [k for k in axes if k not in prob.parameters]
    if unknown:
        raise ArgumentError(
            "--grid", f"unknown parameter(s) {', '.join(unknown)} of model '{prob.model.name}'"
        )
    if workers is None and scheduler is None:
        return EquilibriumGrid(prob.name, list(axes), solve_points(task, points))
    from .parallel import map_chunks

    parts, n_workers, _ = map_chunks(
        solve_points, task, points, workers=workers, scheduler=scheduler, chunk=chunk
    )
    return EquilibriumGrid(prob.name, list(axes), [pt for part in parts for pt in part], n_workers)
