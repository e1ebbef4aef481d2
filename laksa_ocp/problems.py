"""Declarative problems (``problems/*.toml``): model, parameters, law, initial state,
integration span; loaded by name or path into a :class:`Problem`.

Format (every key is checked; unknown keys are errors)::

    extends = "kite_flex/pumping_cycle"   optional: start from that problem (or a path
                                  relative to this file); each key of this file's sections
                                  replaces the base's (sub-tables as a whole)
    [about]                       free text: title, source
    [model]
    name = "kite_surf"            registered model
    parameters = "default"        models/<name>/<file>.toml, or a path relative to this file
    options = { wind = "uniform" } build options of the model
    [model.set]                   parameter overrides, same format as parameter files
    "environment.wind_speed" = { value = 8.0, unit = "m/s" }
    [control]
    law = "constant" | "open_loop" | "rate_pid"
    ...                           see the law readers below
    [equilibrium]
    laksa_quirk = false           true: keep the law's control rates at tau = 0 (LAKSA)
    [equilibrium.laksa_solve]     optional: LAKSA's own unknowns/equations (subset trim,
    free_states = [...]           see laksa_ocp.trim), used when laksa_quirk is true
    residuals = [...]
    [initial_state]
    from = "equilibrium" | "laksa_state"
    laksa_state = [...]           LAKSA's dimensionless state vector (closed-loop order)
    [simulation]
    end = { value = 15.0, unit = "tau" }   or unit = "s"
    step = { value = 0.001, unit = "tau" }
    method = "cvodes"; rtol = 1e-8; atol = 1e-10
    [expected]                    reference numbers for the regression tests
    [ocp]                         an optimal-control problem, see laksa_ocp.ocp.problem_setup
    [periodic_orbit]              periodic-orbit shooting, see laksa_ocp.periodic.read_periodic_settings
    [branch]                      an equilibrium branch, see laksa_ocp.branch_setup
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from . import checks
from .branch_results import Branch
from .branch_setup import BranchSettings, problem_branch, read_branch
from .checks import ArgumentError, structure_limits
from .continuation import BranchOptions
from .control_laws import ConstantControls, ControlLaw
from .dynamics import MODELS, build_model, parameter_format
from .exceptions import ProblemError
from .law_readers import read_law
from .model import Model
from .ocp.problem_setup import OcpSetup, read_ocp, solve_problem
from .parameters import ParameterSet, parse_quantity, read_toml
from .periodic import PeriodicOrbit, PeriodicSettings, problem_periodic_orbit, read_periodic_settings
from .plotting import PANEL_KINDS, Panel, unknown_signal
from .resources import data_dir, model_file
from .results import Equilibrium, Trajectory
from .simulate import SimulationOptions, simulate
from .system import System
from .toml_reader import Reader, time_value
from .trim import TrimOptions, equilibrium, subset_residual_functions

SECTIONS = (
    "about",
    "model",
    "control",
    "equilibrium",
    "initial_state",
    "simulation",
    "plots",
    "expected",
    "ocp",
    "periodic_orbit",
    "branch",
)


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
        tau0 = checks.finite_number("tau0", tau0)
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
                checks.finite_number(f"controls[{c!r}]", v)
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
    ):
        """Solve the problem's ``[ocp]`` optimal-control problem from its cold start.

        ``intervals``/``degree`` override the grid, ``refine`` the number of mesh
        refinement passes (``[ocp.refinement] passes``; 0: none).

        Returns an :class:`~laksa_ocp.ocp.OcpSolution` (check ``success``; a failed
        solve keeps its last iterate and names the worst-violated constraints).
        """
        intervals = checks.optional(checks.integer, "intervals", intervals, 1, checks.MAX_INTERVALS)
        degree = checks.optional(checks.integer, "degree", degree, 1, checks.MAX_DEGREE)
        refine = checks.optional(checks.integer, "refine", refine, 0, checks.MAX_REFINE_PASSES)
        return solve_problem(self, intervals=intervals, degree=degree, print_level=print_level, refine=refine)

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
            period = checks.positive_number("period", period)
        if guess is not None and not np.all(np.isfinite(np.asarray(guess, dtype=float))):
            raise ArgumentError("guess", "not finite")
        return problem_periodic_orbit(
            self, guess=guess, period=period, free_period=free_period, with_trajectory=with_trajectory
        )

    def branch(
        self,
        parameter: str | None = None,
        start: float | None = None,
        stop: float | None = None,
        *,
        options: BranchOptions | None = None,
        guess: np.ndarray | None = None,
    ) -> Branch:
        """Branch of equilibria in ``parameter`` from ``start`` to ``stop`` (SI) through
        the problem's own equilibrium, with eigenvalues, folds and Hopf points.

        ``parameter`` is a parameter (``"environment.wind_speed"``), a control
        (``"power_ratio"``) or ``"homotopy"``; the defaults come from the ``[branch]``
        section (see :func:`laksa_ocp.branch_setup.problem_branch`).
        """
        return problem_branch(self, parameter, start, stop, options=options, guess=guess)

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
            more than :data:`~laksa_ocp.checks.MAX_OUTPUT_POINTS` points.
        """
        end = self.tau_end if end is None else checks.positive_number("end", end)
        step = self.tau_step if step is None else checks.positive_number("step", step)
        if end / step > checks.MAX_OUTPUT_POINTS:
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


def signal_sizes(model: Model, law: ControlLaw) -> dict[str, int]:
    """Every signal of a trajectory of ``model`` closed by ``law`` (states, law states,
    controls, outputs) and its number of components."""
    sizes = {n: 1 for n in (*model.state_names, *law.state_names, *model.control_names)}
    sizes.update({v.name: v.size for v in model.outputs})
    return sizes


def _default_problem(model_name: str) -> Problem:
    fmt = parameter_format(model_name)
    ppath = model_file(model_name, fmt.default_file)
    model = build_model(model_name, **fmt.structure_options(ppath))
    params = fmt.read(ppath, model.parameters)
    return Problem(name=model_name, model=model, parameters=params, law=ConstantControls())


def _resolve(name_or_path: str | Path) -> Path | None:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return p
    candidate = data_dir("problems") / f"{name_or_path}.toml"
    return candidate if candidate.exists() else None


def merge_tables(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``override`` section by section: a section of both keeps the
    base's keys and takes the override's; each key (a value, a sub-table such as
    ``[ocp.homotopy]``, an array of tables such as ``[[ocp.bounds]]``) is replaced as a
    whole, so an override never inherits half of a sub-table."""
    out = dict(base)
    for k, v in override.items():
        out[k] = {**out[k], **v} if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_problem_data(path: Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """A problem file's tables, with ``extends = "<problem or path>"`` resolved: the
    file is the named problem with its own keys merged over it (:func:`merge_tables`).
    A relative path in ``extends`` is taken from the file's folder."""
    data = read_toml(path)
    base = data.pop("extends", None)
    if base is None:
        return data
    file = str(path)
    if not isinstance(base, str):
        raise ProblemError(f"expected a problem name or path, got {base!r}", file=file, key="extends")
    base_path = path.parent / base if base.endswith(".toml") else _resolve(base)
    if base_path is None or not base_path.exists():
        raise ProblemError(f"no problem called '{base}'", file=file, key="extends")
    chain = (*_chain, path.resolve())
    if base_path.resolve() in chain:
        raise ProblemError(f"circular extends through '{base}'", file=file, key="extends")
    return merge_tables(read_problem_data(base_path, chain), data)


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
    path = _resolve(name_or_path)
    if path is None:
        if name in MODELS:
            return _default_problem(name)
        from .resources import bundled_problems

        raise ProblemError(
            f"no problem or model called '{name}'; bundled problems: "
            f"{', '.join(bundled_problems())}; models: {', '.join(sorted(MODELS))}"
        )
    file = str(path)
    data = read_problem_data(path)
    for k in data:
        if k not in SECTIONS:
            raise ProblemError(f"unknown section; allowed: {', '.join(SECTIONS)}", file=file, key=k)
    root = Reader(data, file, "")
    about = root.get("about", dict, {})
    mr = root.sub("model")
    model_name = mr.get("name", str, choices=tuple(sorted(MODELS)))
    fmt = parameter_format(model_name)
    pfile = mr.get("parameters", str, fmt.default_file)
    bundled = "/" not in pfile and not pfile.endswith(".toml")
    ppath = model_file(model_name, pfile) if bundled else path.parent / pfile
    opts = {**fmt.structure_options(ppath), **dict(mr.get("options", dict, {}))}
    try:
        structure_limits(model_name, opts)
    except ArgumentError as exc:
        raise ProblemError(str(exc), file=file, key="model.options") from None
    try:
        model = build_model(model_name, **opts)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"invalid model options: {exc}", file=file, key="model.options") from None
    params = fmt.read(ppath, model.parameters)
    overrides = mr.get("set", dict, {})
    if overrides:
        specs = {s.name: s for s in model.parameters}
        given = {n: params[n] for n in specs}
        for dotted, entry in overrides.items():
            if dotted not in specs:
                raise ProblemError(
                    f"unknown parameter; allowed: {', '.join(specs)}",
                    file=file,
                    key=f"model.set.{dotted}",
                )
            given[dotted] = parse_quantity(entry, specs[dotted], file=file)
        params = ParameterSet(model.parameters, given, source=file, sources=params.sources)
    mr.finish()

    law: ControlLaw = ConstantControls()
    if "control" in data:
        law = read_law(root.sub("control"), model)

    eqr = root.sub("equilibrium", {})
    quirk = eqr.get("laksa_quirk", bool, False)
    laksa_solve = None
    if "laksa_solve" in eqr.data:
        ls = eqr.sub("laksa_solve")
        laksa_solve = {}
        for k in ("free_states", "residuals"):
            v = ls.get(k, list)
            if not all(isinstance(e, str) for e in v):
                raise ProblemError("expected a list of strings", file=file, key=ls.key(k))
            laksa_solve[k] = tuple(v)
        ls.finish()
        try:
            subset_residual_functions(model, laksa_solve["free_states"], laksa_solve["residuals"])
        except (KeyError, ValueError) as exc:
            raise ProblemError(str(exc).strip("\"'"), file=file, key=ls.key("residuals")) from None
    eqr.finish()

    ir = root.sub("initial_state", {})
    initial: dict[str, Any] = {
        "from": ir.get("from", str, "equilibrium", choices=("equilibrium", "laksa_state"))
    }
    if initial["from"] == "laksa_state":
        vec = ir.get("laksa_state", list)
        n = model.n_states + len(law.state_names)
        if len(vec) != n or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vec):
            raise ProblemError(f"expected a list of {n} numbers", file=file, key="initial_state.laksa_state")
        bad = [i for i, v in enumerate(vec) if not np.isfinite(v)]
        if bad:
            raise ProblemError(
                f"entries {bad} are not finite numbers", file=file, key="initial_state.laksa_state"
            )
        initial["laksa_state"] = [float(v) for v in vec]
    ir.finish()

    T = model.reference_scales(params.vector())[1]
    sr = root.sub("simulation", {})

    tau_end = time_value(sr, "end", T, 10.0, positive=True)
    tau_step = time_value(sr, "step", T, 0.01, positive=True)
    try:
        sim_opts = SimulationOptions(
            method=sr.get("method", str, "cvodes", choices=("cvodes", "idas")),
            rtol=sr.number("rtol", 1e-8, positive=True, minimum=0.0),
            atol=sr.number("atol", 1e-10, positive=True, minimum=0.0),
        )
    except ValueError as exc:
        raise ProblemError(str(exc), file=file, key="simulation") from None
    sr.finish()
    plots = []
    sizes = signal_sizes(model, law)
    for k, entry in enumerate(root.get("plots", list, [])):
        pr = Reader(entry, file, f"plots[{k}]")
        names = pr.get("signals", list)
        if not names or not all(isinstance(n, str) for n in names):
            raise ProblemError("expected a non-empty list of signal names", file=file, key=pr.key("signals"))
        kind = pr.get("kind", str, "time", choices=PANEL_KINDS)
        for n in names:
            why = unknown_signal(n, sizes)
            if why and not (kind == "wind_window" and sizes.get(n) == 3):  # a position vector
                raise ProblemError(f"{why}; signals: {', '.join(sizes)}", file=file, key=pr.key("signals"))
        plots.append(Panel(pr.get("name", str), tuple(names), pr.get("title", str, ""), kind))
        pr.finish()
    expected = root.get("expected", dict, {})
    ocp = read_ocp(root.sub("ocp"), model, T) if "ocp" in data else None
    periodic = read_periodic_settings(root.sub("periodic_orbit"), T) if "periodic_orbit" in data else None
    branch = read_branch(root.sub("branch"), model) if "branch" in data else None
    problem_name = name if _resolve(name) and not Path(name).suffix else path.stem
    return Problem(
        name=problem_name,
        model=model,
        parameters=params,
        law=law,
        file=file,
        about=dict(about),
        laksa_quirk=quirk,
        laksa_solve=laksa_solve,
        initial=initial,
        tau_end=tau_end,
        tau_step=tau_step,
        sim_options=sim_opts,
        expected=dict(expected),
        plots=plots,
        ocp=ocp,
        periodic=periodic,
        branch_settings=branch,
    )
