"""An optimal-control problem of a problem file: its cold start and its solve.

The ``[ocp]`` section is read by :mod:`laksa_ocp.inputs.ocp` into an :class:`OcpSetup`;
:func:`solve_problem` builds the transcription, samples the cold start
(:func:`sampled_guess`) and solves (homotopy, coarse-to-fine, refinement).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..exceptions import ProblemError
from .chains import ControlChains
from .collocation import Transcription, guess_from_samples
from .layout import Guess
from .multistart import Multistart, best_start, perturbed_sampler, spread, start_record
from .orbit_guess import Orbit, orbit_states, periodic_sampler
from .protocols import OcpProblem
from .reduced_start import ReducedStart, reduced_sampler
from .refine import grid_continuation
from .refine import refine as refine_solution
from .solve import OcpSolution, solve
from .spec import (
    Collocation,
    OcpSpec,
)

log = logging.getLogger(__name__)

#: ``sample(tau) -> (x, v)``: augmented state and decisions of a cold start at ``tau``
Sampler = Callable[[float], tuple[np.ndarray, np.ndarray]]

GUESS_SOURCES = ("simulation", "equilibrium", "circle", "figure_eight", "reduced_model")
#: the sources that prescribe a crosswind path (:mod:`laksa_ocp.ocp.orbit_guess`)
PATH_SOURCES = ("circle", "figure_eight")


@dataclass(frozen=True)
class GuessSetup:
    """Where the cold start comes from.

    ``source`` ``"simulation"``: the problem's law is flown from its initial state and
    the window ``[start, start + horizon guess]`` (tau) is sampled; ``"equilibrium"``:
    the equilibrium state at every node; ``"circle"`` or ``"figure_eight"``: the
    kinematic path ``circle`` (a loop or a figure-eight,
    :mod:`laksa_ocp.ocp.orbit_guess`), whose period is the horizon guess;
    ``"reduced_model"``: the optimum of the problem ``reduced`` (a reduced model of the
    same vehicle, :mod:`laksa_ocp.ocp.reduced_start`), solved first.
    """

    source: str = "simulation"
    start_tau: float = 0.0
    circle: Orbit | None = None
    reduced: ReducedStart | None = None


@dataclass(frozen=True)
class OcpSetup:
    """An optimal-control problem read from a problem file.

    ``phase_from_guess``: the phase-fixing value is taken from the guess at t = 0.
    """

    spec: OcpSpec
    guess: GuessSetup = field(default_factory=GuessSetup)
    horizon_guess_tau: float = 1.0
    phase_from_guess: bool = False
    expected: dict[str, Any] = field(default_factory=dict)
    multistart: Multistart = field(default_factory=Multistart)

    def with_grid(self, intervals: int | None = None, degree: int | None = None) -> OcpSetup:
        """Same problem on another collocation grid."""
        c = self.spec.collocation
        col = Collocation(
            intervals=intervals or c.intervals, degree=degree or c.degree, scheme=c.scheme, grid=None
        )
        return replace(self, spec=replace(self.spec, collocation=col))


def sampled_guess(
    problem: OcpProblem, setup: OcpSetup, perturbation: float = 0.0, seed: int | None = None
) -> tuple[Sampler, np.ndarray]:
    """``sample(tau) -> (x, v)`` over the guess window, and the window's start state.

    ``x`` is the augmented OCP state (model states, then control-chain states) and ``v``
    the chain decisions, both from the problem's law. ``perturbation``/``seed`` perturb
    the cold start of a reduced-model start's own problem (the other sources are
    perturbed by the caller).
    """
    model, p, system = problem.model, problem.p, problem.system
    chains = ControlChains.of(model, setup.spec.extra_derivatives, free=setup.spec.free_controls)
    T = setup.horizon_guess_tau
    iu = {n: i for i, n in enumerate(model.control_names)}

    def pick(u: np.ndarray, names: list[str]) -> np.ndarray:
        # levels beyond the model's controls start at zero
        return np.array([u[iu[n]] if n in iu else 0.0 for n in names])

    if setup.guess.source in PATH_SOURCES:
        length = model.reference_scales(p)[0]
        if abs(setup.guess.circle.radius - length) > 1e-9 * length:
            raise ProblemError(
                f"the guess path's radius must be the model's reference tether length {length:g} m "
                f"(got {setup.guess.circle.radius:g} m)",
                file=problem.file,
                key="ocp.guess.radius",
            )
        Y, T_loop, windings = orbit_states(model, p, setup.guess.circle)
        if windings != dict(setup.spec.windings):
            raise ProblemError(
                f"the {setup.guess.source} guess winds {windings or 'no angle'} per period, the "
                f"problem declares {dict(setup.spec.windings) or 'none'}; set [ocp] windings to "
                "match (or flip ocp.guess.rotation)",
                file=problem.file,
                key="ocp.windings",
            )
        offsets = np.zeros(model.n_states)
        for name, turns in windings.items():
            offsets[model.state_index(name)] = 2 * np.pi * turns
        along = periodic_sampler(Y, T_loop, offsets)
        u = model.control_vector(None, p)
        z, v = pick(u, chains.state_names), pick(u, chains.decision_names)
        scale = T_loop / T  # the horizon guess may differ from the loop's period

        def sample_circle(s: float):
            return np.concatenate([along(s * scale), z]), v

        return sample_circle, sample_circle(0.0)[0]
    if setup.guess.source == "reduced_model":
        sample_reduced = reduced_sampler(
            model,
            p,
            setup.guess.reduced,
            chains,
            model.control_vector(None, p),
            T,
            perturbation=perturbation,
            seed=seed,
        )
        return sample_reduced, sample_reduced(0.0)[0]
    if setup.guess.source == "equilibrium":
        eq = problem.equilibrium()
        u = problem.equilibrium_controls()
        z, v = pick(u, chains.state_names), pick(u, chains.decision_names)
        x = np.concatenate([eq.y, z])
        return (lambda s: (x, v)), x
    start = setup.guess.start_tau
    steps = max(400, int(40 * T))
    tau = start + np.linspace(0.0, T, steps + 1)
    grid_step = T / steps
    traj = problem.simulate(end=start + T + 1e-12, step=grid_step)
    if traj.status != "completed":
        raise ProblemError(
            f"the guess simulation stopped at tau = {traj.tau[-1]:.4g}: {traj.message}",
            file=problem.file,
            key="ocp.guess",
        )
    Y = np.array([np.interp(tau, traj.tau, traj.y[:, j]) for j in range(traj.y.shape[1])]).T
    U = np.array([np.asarray(system.controls(t, y, p)).ravel() for t, y in zip(tau, Y, strict=True)])
    t_rel = tau - start
    ny = model.n_states

    def sample(s: float):
        s = float(np.clip(s, 0.0, T))
        y = np.array([np.interp(s, t_rel, Y[:, j]) for j in range(ny)])
        u = np.array([np.interp(s, t_rel, U[:, j]) for j in range(U.shape[1])])
        return np.concatenate([y, pick(u, chains.state_names)]), pick(u, chains.decision_names)

    return sample, sample(0.0)[0]


def solve_problem(
    problem: OcpProblem,
    setup: OcpSetup | None = None,
    *,
    intervals: int | None = None,
    degree: int | None = None,
    print_level: int | None = None,
    refine: int | None = None,
    perturbation: float = 0.0,
    seed: int | None = None,
    parametric: bool = False,
    jobs: int | None = None,
) -> OcpSolution:
    """Build the problem's optimal-control NLP, cold-start it and solve (then refine
    the grid if the problem asks for it, see :mod:`laksa_ocp.ocp.refine`).

    Parameters
    ----------
    problem
        A :class:`~laksa_ocp.problems.Problem` (its model, parameters and law; the law
        provides the cold start).
    setup
        The OCP (default: the problem's ``[ocp]`` section).
    intervals, degree
        Override the collocation grid.
    print_level
        IPOPT verbosity (0 silent, 5 per iteration).
    refine
        Refinement passes (overrides ``[ocp.refinement] passes``; 0 solves on the grid
        alone).
    perturbation, seed
        Solve once from the cold start perturbed by this relative amount with this seed
        (:func:`~laksa_ocp.ocp.multistart.perturbed_sampler`), instead of the
        ``[ocp.multistart]`` starts (the horizon guess scaled by the first of its
        ``horizon_factors``).
    parametric
        Build the NLP with the model parameters as NLP parameters (the solution's
        ``transcription`` then re-solves at other parameters without a rebuild, see
        :mod:`laksa_ocp.ocp.power_curve`).
    jobs
        Worker processes for the coarse starts of ``[ocp.multistart] select_on_coarse``
        (overrides its ``processes``; 1: one after the other in this process).

    Returns
    -------
    OcpSolution
        Never raises on a failed solve: ``success`` is false, the last iterate and the
        worst violations are kept. With several starts (``[ocp.multistart]``) the best
        converged one, ``stats["multistart"]`` listing every start and the spread.
    """
    setup = setup or problem.ocp
    if setup is None:
        raise ProblemError("this problem has no [ocp] section", file=problem.file, key="ocp")
    if intervals or degree:
        setup = setup.with_grid(intervals, degree)
    spec = setup.spec
    if print_level is not None:
        spec = replace(spec, solver=replace(spec.solver, print_level=print_level))
        setup = replace(setup, spec=spec)
    ms = setup.multistart
    roundoff = (perturbation, seed) if seed is not None and perturbation > 0 else None
    if ms.total == 1:
        # one start: the first horizon factor's (a problem may declare its start's factor
        # alone, ``horizon_factors = [f]``); a perturbed solve perturbs that start
        first = replace(setup, horizon_guess_tau=setup.horizon_guess_tau * ms.horizon_factors[0])
        sol = _solve_from_start(problem, first, perturbation, seed, parametric)
    else:
        sol = _solve_multistart(problem, setup, parametric, roundoff, jobs)
    sol.problem = problem.name
    passes = spec.refinement.passes if refine is None else int(refine)
    if passes > 0 and sol.success:
        multistart = sol.stats.get("multistart")
        sol = refine_solution(sol, replace(spec.refinement, passes=passes))
        if multistart is not None:
            sol.stats["multistart"] = multistart
    return sol


def _solve_multistart(
    problem: OcpProblem,
    setup: OcpSetup,
    parametric: bool,
    roundoff: tuple[float, int] | None,
    jobs: int | None = None,
) -> OcpSolution:
    """Every start of ``[ocp.multistart]``, the best kept (compared on the coarse grid
    with ``select_on_coarse``, those coarse solves in parallel processes when more than
    one is asked or usable, see :mod:`laksa_ocp.ocp.start_processes`);
    ``roundoff = (relative, seed)`` perturbs every start further, each with its own
    stream (another machine's rounding; the first start's is ``seed``'s, as a single
    start's would be)."""
    ms = setup.multistart
    plan = ms.plan()
    args = [
        (
            replace(setup, horizon_guess_tau=setup.horizon_guess_tau * f),
            ms.perturbation,
            k,
            parametric,
            None if roundoff is None else (roundoff[0], roundoff[1] if index == 0 else [roundoff[1], index]),
        )
        for index, (f, k) in enumerate(plan)
    ]
    on_coarse = coarse_intervals_of(setup.spec) if ms.select_on_coarse else 0
    workers = ms.worker_count(jobs) if on_coarse else 1
    t0, cpu0 = time.perf_counter(), time.process_time()
    outcomes = _coarse_in_processes(problem, args, workers) if workers > 1 else None
    starts: list[_Start | None]
    if outcomes is None:
        workers = 1
        starts, sols, costs = [], [], []
        for a in args:
            w, c = time.perf_counter(), time.process_time()
            starts.append(_start(problem, *a))
            sols.append(starts[-1].solve_coarse() if on_coarse else starts[-1].solve())
            costs.append((time.process_time() - c, time.perf_counter() - w))
    else:
        starts = [None] * len(args)
        sols = [o.solution for o in outcomes]
        costs = [(o.cpu_s, o.wall_s) for o in outcomes]
    records = [
        {**start_record(f, k, s), "cpu_s": c, "wall_s": w}
        for (f, k), s, (c, w) in zip(plan, sols, costs, strict=True)
    ]
    cpu = time.process_time() - cpu0 + (0.0 if outcomes is None else sum(o.cpu_s for o in outcomes))
    wall = time.perf_counter() - t0
    solved = [k for k, s in enumerate(sols) if isinstance(s, OcpSolution)]  # not a lost worker
    kept = solved[best_start([sols[k] for k in solved])]
    if on_coarse:
        start = starts[kept] or _start(problem, *args[kept])
        coarse = sols[kept]
        if coarse.transcription is None:  # solved in a worker: this process's own NLP
            coarse = replace(coarse, transcription=start.coarse_transcription())
        sol = start.continue_to_declared(coarse)
    else:
        sol = sols[kept]
    sol.stats["multistart"] = {
        "starts": records,
        "perturbation": ms.perturbation,
        "kept": kept,
        "compared_on_intervals": on_coarse or sol.transcription.N,
        "processes": workers,
        "cpu_s": cpu,
        "wall_s": wall,
        **spread(records),
    }
    if roundoff is not None:
        sol.stats["perturbation"] = {"relative": roundoff[0], "seed": roundoff[1]}
    return sol


def _coarse_in_processes(problem: OcpProblem, args: list[tuple], workers: int) -> list | None:
    """The coarse homotopies of the starts ``args`` (of :func:`_start`) in ``workers``
    processes; ``None`` when they are to run in this process instead (a problem that
    does not pickle, a daemonic process, or every worker lost)."""
    from .monitor import progress_interval
    from .start_processes import StartTask, can_start_processes, problem_recipe, run_starts

    recipe = problem_recipe(problem) if can_start_processes() else None
    if recipe is None:
        return None
    every = progress_interval()
    tasks = [StartTask(k, recipe, *a, progress_every=every) for k, a in enumerate(args)]
    outcomes = run_starts(tasks, workers)
    if not any(isinstance(o.solution, OcpSolution) for o in outcomes):
        log.warning(
            "every worker process was lost (%s); solving the starts in this process",
            "; ".join(o.solution.status for o in outcomes),
        )
        return None
    return outcomes


def coarse_intervals_of(spec: OcpSpec) -> int:
    """The coarse grid of the homotopy (``[ocp.homotopy] coarse_intervals``; 0: none, or
    not a uniform divisor of the declared grid)."""
    coarse, n = spec.homotopy.coarse_intervals, spec.collocation.intervals
    uniform = spec.collocation.grid is None
    return coarse if coarse and coarse < n and n % coarse == 0 and uniform else 0


@dataclass
class _Start:
    """One cold start built on the declared grid: its sampler, transcription and guess."""

    setup: OcpSetup
    tr: Transcription
    sample: Sampler
    guess: Guess

    @property
    def coarse_intervals(self) -> int:
        """The coarse grid of the homotopy (0: the declared grid directly)."""
        return coarse_intervals_of(self.tr.spec)

    def solve(self) -> OcpSolution:
        """The homotopy (on the coarse grid first if declared), then the declared grid."""
        if self.coarse_intervals:
            return self.continue_to_declared(self.solve_coarse())
        return solve(self.tr, self.guess)

    def coarse_transcription(self) -> Transcription:
        """The NLP on the coarse grid (sharing the declared grid's kernels)."""
        degree = self.tr.spec.homotopy.coarse_degree or self.tr.d
        return self.tr.on_grid(
            replace(self.tr.spec.collocation, intervals=self.coarse_intervals, degree=degree)
        )

    def solve_coarse(self) -> OcpSolution:
        """The homotopy on the coarse grid alone."""
        coarse_tr = self.coarse_transcription()
        guess = guess_from_samples(coarse_tr, self.setup.horizon_guess_tau, self.sample)
        # a step on the way: checked interval by interval only (the declared grid's
        # solution is flown over the whole horizon)
        return solve(coarse_tr, guess, resimulation="intervals")

    def continue_to_declared(self, coarse: OcpSolution) -> OcpSolution:
        """The declared grid warm-started from ``coarse``; if the coarse solve failed, the
        declared grid solved from this cold start as if no coarse grid were declared."""
        n = self.coarse_intervals
        if coarse.success:
            raise_degree = (self.tr.d,) if coarse.transcription.d != self.tr.d else ()
            return grid_continuation(coarse, self.tr.N // n, raise_degree)
        log.warning("the coarse grid (%d intervals) failed (%s); solving the declared grid", n, coarse.status)
        sol = solve(self.tr, self.guess)
        sol.stats["coarse_start"] = {"intervals": n, "status": coarse.status, "used": False}
        return sol


def _start(
    problem: OcpProblem,
    setup: OcpSetup,
    perturbation: float,
    seed: int | None,
    parametric: bool,
    roundoff: tuple[float, int | list[int]] | None = None,
) -> _Start:
    """The cold start perturbed with ``seed`` (``None``: as declared), then by
    ``roundoff``, on the declared grid."""
    spec = setup.spec
    sample, x_start = sampled_guess(problem, setup, perturbation, seed)
    sample = perturbed_sampler(sample, x_start, perturbation, seed)
    if roundoff is not None:
        sample = perturbed_sampler(sample, x_start, *roundoff)
    tr = Transcription(problem.model, problem.p, spec, parametric=parametric)
    if setup.phase_from_guess and spec.phase_fix is not None:
        name = spec.phase_fix[0]
        i = tr.state_names.index(name)
        value = float(x_start[i] * tr.si(tr.state_quantity(name)))
        spec = replace(spec, phase_fix=(name, value))
        tr = Transcription(problem.model, problem.p, spec, parametric=parametric)
    guess = guess_from_samples(tr, setup.horizon_guess_tau, sample)
    return _Start(setup, tr, sample, guess)


def _solve_from_start(
    problem: OcpProblem, setup: OcpSetup, perturbation: float, seed: int | None, parametric: bool = False
) -> OcpSolution:
    """One solve on the declared grid from the cold start perturbed with ``seed``
    (``None``: as declared)."""
    sol = _start(problem, setup, perturbation, seed, parametric).solve()
    if seed is not None:
        sol.stats["perturbation"] = {"relative": perturbation, "seed": seed}
    return sol
