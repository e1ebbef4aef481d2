"""Several cold starts of one optimal-control problem: perturbed copies of the declared
guess, the best optimum kept and the spread reported (``[ocp.multistart]``).

A problem with several local optima close in objective (the AP2 pumping cycle, the
crosswind cycles) lands on one or another depending on the rounding of its path:
another BLAS kernel or thread count, another MUMPS ordering, a compiled or interpreted
kernel. Perturbing the cold start by a round-off-sized relative amount reproduces that
sensitivity on one machine; larger perturbations explore the neighbouring optima
deliberately. Each start ``k >= 1`` multiplies every guess value (states, chain states,
decisions; not the horizon) by ``1 + perturbation * n`` with ``n`` standard normal
draws from a generator seeded with ``seed + k``; start 0 is the declared cold start.
``horizon_factors`` repeats that set of starts with the horizon guess scaled (a
crosswind path is then flown slower or faster, the same path): a deliberate search over
the period, whose local optima differ most.

With ``select_on_coarse`` and a coarse grid (``[ocp.homotopy] coarse_intervals``) the
starts are compared on the coarse grid: each runs the homotopy there, and only the best
coarse optimum is carried to the declared grid (one fine solve instead of one per start).
Those coarse homotopies are independent: ``processes`` runs them in parallel worker
processes (:mod:`laksa_ocp.ocp.start_processes`; by default one per start up to the
usable cores, ``1`` solves them one after the other in this process), each start with
the same arithmetic as in this process.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..options import option

#: the largest number of starts a problem file may ask for (each is a full solve)
MAX_STARTS = 32

Sampler = Callable[[float], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class Multistart:
    """``[ocp.multistart]``: how many cold starts, how far apart, which one is kept.

    Attributes
    ----------
    starts
        Number of solves (1: the declared cold start alone).
    perturbation
        Relative size of each start's perturbation of the guess (standard deviation).
    seed
        Seed of the first perturbed start (start ``k`` uses ``seed + k``).
    horizon_factors
        The horizon guess is scaled by each factor in turn, ``starts`` starts each.
    select_on_coarse
        Compare the starts on the coarse grid and continue the best one alone to the
        declared grid (needs ``[ocp.homotopy] coarse_intervals``).
    processes
        Worker processes for the coarse homotopies of ``select_on_coarse`` (0: one per
        start, at most the usable cores; 1: one after the other in this process).
    """

    starts: int = option(1, minimum=1, maximum=MAX_STARTS)
    perturbation: float = option(0.0, minimum=0.0, maximum=0.5)
    seed: int = option(0, minimum=0, maximum=2**31 - 1)
    horizon_factors: tuple[float, ...] = option((1.0,), minimum=0.1, maximum=10.0)
    select_on_coarse: bool = option(False)
    processes: int = option(0, minimum=0, maximum=MAX_STARTS)

    def __post_init__(self) -> None:
        if not 1 <= self.starts <= MAX_STARTS:
            raise ValueError(f"starts must lie in [1, {MAX_STARTS}], got {self.starts}")
        if not (np.isfinite(self.perturbation) and 0.0 <= self.perturbation <= 0.5):
            raise ValueError(f"perturbation must lie in [0, 0.5], got {self.perturbation}")
        if not self.horizon_factors or not all(0.1 <= f <= 10.0 for f in self.horizon_factors):
            raise ValueError(
                f"horizon_factors must be a non-empty list in [0.1, 10], got {list(self.horizon_factors)}"
            )
        if not 0 <= self.processes <= MAX_STARTS:
            raise ValueError(f"processes must lie in [0, {MAX_STARTS}], got {self.processes}")
        if self.starts * len(self.horizon_factors) > MAX_STARTS:
            raise ValueError(f"starts x horizon_factors: at most {MAX_STARTS} solves in all")
        if self.starts > 1 and self.perturbation == 0.0:
            raise ValueError(
                f"starts = {self.starts} needs a perturbation > 0 (identical starts, identical solves)"
            )

    @property
    def total(self) -> int:
        """Number of solves in all."""
        return self.starts * len(self.horizon_factors)

    def start_seeds(self) -> list[int | None]:
        """The perturbation seed of every start of one horizon factor (``None``: the
        declared cold start)."""
        return [None] + [self.seed + k for k in range(1, self.starts)]

    def plan(self) -> list[tuple[float, int | None]]:
        """``(horizon factor, seed)`` of every start, in order."""
        return [(f, k) for f in self.horizon_factors for k in self.start_seeds()]

    def worker_count(self, jobs: int | None = None) -> int:
        """Processes for the coarse starts: ``jobs`` if given (``optimize --jobs``), else
        ``processes``, else one per start up to :func:`usable_cores`; never more than
        the starts."""
        asked = jobs or self.processes or usable_cores()
        return max(1, min(asked, self.total))


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform tells it)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on every platform
        return max(1, os.cpu_count() or 1)


def perturbed_sampler(
    sample: Sampler, x_start: np.ndarray, relative: float, seed: int | Sequence[int] | None
) -> Sampler:
    """``sample`` with every returned value multiplied by a fixed ``1 + relative * n``
    (``n`` standard normal, one draw per component, from ``default_rng(seed)``; a
    sequence of integers seeds one stream per start of a multistart);
    ``sample`` itself when ``seed`` is ``None`` or ``relative`` is 0."""
    if seed is None or relative == 0.0:
        return sample
    rng = np.random.default_rng(seed)
    fx = 1.0 + relative * rng.standard_normal(np.size(x_start))
    _, v0 = sample(0.0)
    fv = 1.0 + relative * rng.standard_normal(np.size(v0))

    def perturbed(s: float) -> tuple[np.ndarray, np.ndarray]:
        x, v = sample(s)
        return np.asarray(x) * fx, np.asarray(v) * fv

    return perturbed


def start_record(factor: float, seed: int | None, sol: Any) -> dict[str, Any]:
    """One start's line in ``stats["multistart"]["starts"]``."""
    return {
        "horizon_factor": factor,
        "seed": seed,
        "status": sol.status,
        "success": bool(sol.success),
        "objective": float(sol.objective),
        "cost": float(sol.cost),
        "period_s": float(sol.period),
        "iterations": int(sol.stats.get("iterations", -1)),
    }


def best_start(solutions: list[Any]) -> int:
    """Index of the converged solution of least NLP cost (of least cost overall if
    none converged)."""
    good = [k for k, s in enumerate(solutions) if s.success and np.isfinite(s.cost)]
    pool = good or list(range(len(solutions)))
    return min(pool, key=lambda k: solutions[k].cost if np.isfinite(solutions[k].cost) else np.inf)


def spread(records: list[dict[str, Any]]) -> dict[str, float]:
    """Objective and period range over the converged starts: min, max and the relative
    spread ``(max - min) / |max|`` of the objective (``nan`` without a converged start)."""
    objs = np.array([r["objective"] for r in records if r["success"]], dtype=float)
    periods = np.array([r["period_s"] for r in records if r["success"]], dtype=float)
    if objs.size == 0:
        nan = float("nan")
        return {"objective_min": nan, "objective_max": nan, "relative_spread": nan}
    hi = float(objs.max())
    return {
        "objective_min": float(objs.min()),
        "objective_max": hi,
        "relative_spread": float((hi - objs.min()) / abs(hi)) if hi else float("nan"),
        "period_min_s": float(periods.min()),
        "period_max_s": float(periods.max()),
    }
