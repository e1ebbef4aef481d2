"""Declarative problems: model, parameters, law, initial state, integration span (and
optionally an optimal-control problem, a periodic orbit and an equilibrium branch),
loaded by name or path into a :class:`Problem`. The file format is that of :mod:`laksa_ocp.inputs.problem`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .branch_setup import BranchSettings, problem_branch
from .checks import (
    MAX_DEGREE,
    MAX_INTERVALS,
    MAX_OUTPUT_POINTS,
    MAX_REFINE_PASSES,
    ArgumentError,
    finite_number,
    integer,
    optional,
    positive_number,
)
from .exceptions import ProblemError
from .inputs.problem import read_problem, resolve_problem
from .laws.base import ControlLaw
from .laws.open_loop import ConstantControls
from .model import Model
from .ocp.multistart import MAX_STARTS
from .ocp.problem_setup import OcpSetup, solve_problem
from .options import default_of
from .parameters import ParameterSet
from .periodic import PeriodicOrbit, PeriodicSettings, problem_periodic_orbit
from .plotting import Panel
from .registry import MODELS, build_model, parameter_format
from .resources import bundled_problems, model_file
from .results import Equilibrium, Trajectory
from .simulate import SimulationOptions, simulate
from .system import System
from .trim import TrimOptions, equilibrium


@dataclass
class Problem:
    """A loaded problem: model, parameters, control law and run settings.

    Use :func:`load_problem` to make one.
    """

    name: str
    model: Model
    parameters: ParameterSet
    law: ControlLaw
    file: str | None = None
    about: dict[str, Any] = field(default_factory=dict)
    laksa_quirk: bool = False
    laksa_solve: dict[str, tuple[str, ...]] | None = None
    initial: dict[str, Any] = field(default_factory=lambda: {"from": "equilibrium"})
    tau_end: float = 10.0
    tau_step: float = 0.01
    sim_options: SimulationOptions = field(default_factory=SimulationOptions)
    trim_options: TrimOptions = field(default_factory=TrimOptions)
    expected: dict[str, Any] = field(default_factory=dict)
    plots: list[Panel] = field(default_factory=list)
    ocp: OcpSetup | None = None
    periodic: PeriodicSettings | None = None
    branch_settings: BranchSettings | None = None

    @property
    def p(self) -> np.ndarray:
        """Parameter vector (SI, model order)."""
        return self.parameters.vector()

    @cached_property
    def system(self) -> System:
        """The model closed by the problem's law."""
        return System(self.model, self.law)

    @property
    def time_scale(self) -> float:
        """Seconds per unit of tau."""
        return self.model.reference_scales(self.p)[1]

    def rhs(self, tau: float, y: np.ndarray) -> np.ndarray:
        """``dy/dtau`` with the problem's law applied at ``tau`` (LAKSA order, numpy)."""
        y = np.asarray(y, dtype=float).ravel()
        if y.size != self.system.n_states:
            raise ValueError(
                f"y has {y.size} entries; problem '{self.name}' has {self.system.n_states} states "
                f"({', '.join(self.system.state_names)})"
            )
        return self.system.evaluate_rhs(float(tau), y, self.p)

    def equilibrium_controls(self, *, laksa_quirk: bool | None = None, tau0: float = 0.0) -> np.ndarray:
        """Dimensionless controls used for the equilibrium.

        The law's controls frozen at ``tau0`` with zero rates; with ``laksa_quirk`` the
        law's rates at ``tau0`` are kept as LAKSA's equilibrium finder does (only for laws
        without states).
        """
        quirk = self.laksa_quirk if laksa_quirk is None else laksa_quirk
        if quirk and not self.law.state_names:
            x = np.zeros(self.system.n_states)
            return np.asarray(self.system.controls(tau0, x, self.p)).ravel()
        return self.model.control_vector(self.law.frozen_controls(self.model), self.p)

    def equilibrium(
        self,
        *,
        laksa_quirk: bool | None = None,
        guess: np.ndarray | None = None,
        controls: Mapping[str, float] | None = None,
        tau0: float = 0.0,
        free_states: Sequence[str] | None = None,
        residuals: Sequence[str] | None = None,
    ) -> Equilibrium:
        """Equilibrium of the model and its linear stability.

        Parameters
        ----------
        laksa_quirk
            Override the problem's ``[equilibrium] laksa_quirk`` (see
            :meth:`equilibrium_controls`).
        guess
            Initial state (LAKSA order); default the model's trim guess.
        controls
            Constant controls in SI (overrides the law), e.g. ``{"bar_angle": 0.0436}``.
        tau0
            Time at which the law is frozen and the wind evaluated.
        free_states, residuals
            Subset trim (see :func:`laksa_ocp.trim.trim`). By default every state and
            the full right-hand side, except with the LAKSA quirk (and no ``controls``)
            when the problem has an ``[equilibrium.laksa_solve]`` table: then LAKSA's
            unknowns and equations from that table.

        A law may carry its own procedure (e.g. LAKSA's KiteFlex fly-gen trim, which
        also solves for the motor torque and the aileron); it is used when neither
        ``controls``, ``guess`` nor ``free_states`` is given.
        """
        quirk = self.laksa_quirk if laksa_quirk is None else laksa_quirk
        tau0 = finite_number("tau0", tau0)
        if guess is not None:
            guess = np.asarray(guess, dtype=float).ravel()
            n = self.model.n_states
            if guess.size != n or not np.all(np.isfinite(guess)):
                names = ", ".join(self.model.state_names)
                raise ArgumentError("guess", f"expected {n} finite numbers ({names})")
        if controls is not None:
            unknown = [c for c in controls if c not in self.model.control_names]
            if unknown:
                names = ", ".join(self.model.control_names)
                raise ArgumentError("controls", f"unknown control(s) {', '.join(unknown)}; controls: {names}")
            for c, v in controls.items():
                finite_number(f"controls[{c!r}]", v)
        procedure = self.law.equilibrium_procedure()
        if procedure is not None and controls is None and guess is None and free_states is None:
            return procedure(self, tau0=tau0)
        if controls is not None:
            u = self.model.control_vector({**self.law.frozen_controls(self.model), **controls}, self.p)
        else:
            u = self.equilibrium_controls(laksa_quirk=quirk, tau0=tau0)
            if quirk and self.laksa_solve and free_states is None and residuals is None:
                free_states = self.laksa_solve["free_states"]
                residuals = self.laksa_solve["residuals"]
        return equilibrium(
            self.model,
            self.p,
            u,
            guess,
            tau0=tau0,
            options=self.trim_options,
            free_states=free_states,
            residuals=residuals,
        )

    def solve(
        self,
        *,
        intervals: int | None = None,
        degree: int | None = None,
        print_level: int | None = None,
        refine: int | None = None,
        jobs: int | None = None,
    ):
        """Solve the problem's ``[ocp]`` optimal-control problem from its cold start.

        ``intervals``/``degree`` override the grid, ``refine`` the number of mesh
        refinement passes (``[ocp.refinement] passes``; 0: none), ``jobs`` the worker
        processes of the coarse starts (``[ocp.multistart] processes``; 1: in this
        process).

        Returns an :class:`~laksa_ocp.ocp.OcpSolution` (check ``success``; a failed
        solve keeps its last iterate and names the worst-violated constraints).
        """
        intervals = optional(integer, "intervals", intervals, 1, MAX_INTERVALS)
        degree = optional(integer, "degree", degree, 1, MAX_DEGREE)
        refine = optional(integer, "refine", refine, 0, MAX_REFINE_PASSES)
        jobs = optional(integer, "jobs", jobs, 1, MAX_STARTS)
        return solve_problem(
            self, intervals=intervals, degree=degree, print_level=print_level, refine=refine, jobs=jobs
        )

    def power_curve(
        self,
        winds,
        *,
        parameter: str = "environment.wind_speed",
        max_step: float | None = None,
        retries: int = 2,
        intervals: int | None = None,
        refine: int | None = None,
    ):
        """Optimal cycles of the ``[ocp]`` problem at the wind speeds ``winds`` [m/s]: the
        problem solved at its own wind speed as :meth:`solve` solves it, then
        continuation on one parametric NLP (each point warm-started from its neighbour;
        a failed step retried with half the step, a point still failing reported with
        its status).

        Returns a :class:`~laksa_ocp.ocp.power_curve.PowerCurve` (``write(folder)``
        writes its table, plot and solutions), see :mod:`laksa_ocp.ocp.power_curve`.
        """
        from .ocp.power_curve import power_curve

        intervals = optional(integer, "intervals", intervals, 1, MAX_INTERVALS)
        refine = optional(integer, "refine", refine, 0, MAX_REFINE_PASSES)
        retries = integer("retries", retries, 0)
        if max_step is not None:
            max_step = positive_number("max_step", max_step)
        winds = [positive_number("winds", w) for w in np.atleast_1d(np.asarray(winds, float))]
        return power_curve(
            self,
            winds,
            parameter=parameter,
            max_step=max_step,
            retries=retries,
            intervals=intervals,
            refine=refine,
        )

    def periodic_orbit(
        self,
        *,
        guess: np.ndarray | None = None,
        period: float | None = None,
        free_period: bool | None = None,
        with_trajectory: bool = True,
    ) -> PeriodicOrbit:
        """Periodic orbit near the initial state (or ``guess``), with its Floquet multipliers.

        Settings from the ``[periodic_orbit]`` section, the period from it or from the law
        (see :func:`laksa_ocp.periodic.problem_periodic_orbit`).
        """
        if period is not None:
            period = positive_number("period", period)
        if guess is not None and not np.all(np.isfinite(np.asarray(guess, dtype=float))):
            raise ArgumentError("guess", "not finite")
        return problem_periodic_orbit(
            self, guess=guess, period=period, free_period=free_period, with_trajectory=with_trajectory
        )

    #: Branch of equilibria through the problem's own (:func:`~laksa_ocp.branch_setup.problem_branch`).
    branch = problem_branch

    def identify(self, data, free: Sequence[str], signals: Sequence[str], **kwargs):
        """Fit the free parameters (and the initial state) to measured flight data.

        The problem's parameters are the start of the free ones and the values of the
        others; ``data`` is a :class:`~laksa_ocp.flight_data.FlightData` or a CSV path.
        Keywords as :func:`laksa_ocp.identification.identify` (``noise``, ``start``,
        ``bounds``, ``options``...). Returns an
        :class:`~laksa_ocp.identification.IdentificationResult` (check ``success``).
        """
        from .identification import identify

        return identify(self.model, self.parameters, data, free, signals, label=self.name, **kwargs)

    def initial_state(self) -> np.ndarray:
        """Closed-loop initial state (LAKSA order and scaling)."""
        if self.initial["from"] == "laksa_state":
            return np.asarray(self.initial["laksa_state"], dtype=float)
        eq = self.equilibrium()
        return np.concatenate([eq.y, self.law.initial_states()])

    def tau_grid(self, end: float | None = None, step: float | None = None) -> np.ndarray:
        """Output grid ``0:step:end`` (dimensionless).

        Raises
        ------
        ArgumentError
            If ``end`` or ``step`` is not a finite number > 0, or the grid would have
            more than :data:`~laksa_ocp.MAX_OUTPUT_POINTS` points.
        """
        end = self.tau_end if end is None else positive_number("end", end)
        step = self.tau_step if step is None else positive_number("step", step)
        if end / step > MAX_OUTPUT_POINTS:
            raise ArgumentError(
                "end", f"{end:g} gives {end / step:.3g} output points of {step:g}; at most 1e7"
            )
        if round(end / step) < 1:
            raise ArgumentError("end", f"{end:g} is shorter than one output step ({step:g})")
        n = int(round(end / step))
        return np.linspace(0.0, n * step, n + 1)

    def simulate(
        self,
        *,
        end: float | None = None,
        step: float | None = None,
        x0: np.ndarray | None = None,
        options: SimulationOptions | None = None,
        progress=None,
    ) -> Trajectory:
        """Integrate the problem (dimensionless ``end``/``step`` override the file).

        Raises
        ------
        ArgumentError
            For a bad ``end``, ``step`` or ``x0`` (checked before any work).
        """
        grid = self.tau_grid(end, step)
        if x0 is not None:
            x0 = np.asarray(x0, float).ravel()
            n = self.system.n_states
            if x0.size != n or not np.all(np.isfinite(x0)):
                raise ArgumentError(
                    "x0", f"expected {n} finite numbers ({', '.join(self.system.state_names)})"
                )
        x0 = self.initial_state() if x0 is None else x0
        return simulate(
            self.system,
            self.p,
            x0,
            grid,
            options or self.sim_options,
            progress=progress,
            meta={"problem": self.name},
        )


def _default_problem(model_name: str) -> Problem:
    fmt = parameter_format(model_name)
    ppath = model_file(model_name, fmt.default_file)
    model = build_model(model_name, **fmt.structure_options(ppath))
    params = fmt.read(ppath, model.parameters)
    return Problem(name=model_name, model=model, parameters=params, law=ConstantControls())


def load_problem(name_or_path: str | Path) -> Problem:
    """Load a bundled problem by name (``"kite_surf/pull_up"``), a model name
    (``"kite_surf"``: default parameters, nominal constant controls) or a TOML path.

    Raises
    ------
    ProblemError
        For an unknown name or an invalid file (the message names file and key).
    """
    if not isinstance(name_or_path, (str, Path)):
        raise ArgumentError(
            "name_or_path", f"expected a problem or model name or a path, got {name_or_path!r}"
        )
    name = str(name_or_path)
    path = resolve_problem(name_or_path)
    if path is None:
        if name in MODELS:
            return _default_problem(name)
        raise ProblemError(
            f"no problem or model called '{name}'; bundled problems: "
            f"{', '.join(bundled_problems())}; models: {', '.join(sorted(MODELS))}"
        )
    defaults = {f: default_of(Problem, f) for f in ("tau_end", "tau_step")}
    problem_name = name if resolve_problem(name) and not Path(name).suffix else path.stem
    return Problem(name=problem_name, **read_problem(path, defaults))
