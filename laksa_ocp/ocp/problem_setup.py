"""The ``[ocp]`` section of a problem file: an optimal-control problem declared in TOML.

Format (every key is checked; values with units are ``{ value = x, unit = "u" }`` in the
variable's SI unit, or ``deg``/``deg/s`` for angles and angular rates)::

    [ocp]
    periodic = true
    extra_derivatives = 1       # the model's highest control rates become states
    dynamics = "explicit"       # collocate the ODE instead of E(y) ydot = f (default "implicit")
    scale_residuals = true      # balance the implicit residual rows by their inertia
    windings = { psi = -1 }     # angles that turn over the horizon: x(T) = x(0) + 2 pi n
    free_controls = ["power_ratio", "bar_angle"]
    fixed_controls = { power_ratio = 0.5 }          # SI values of controls not optimised
    horizon = { guess = { value = 12.566, unit = "tau" }, lower = ..., upper = ... }
                                                    # or { fixed = {...} }; unit "s" or "tau"
    phase_fix = { state = "varphi", value = "guess" } # or a value with unit
    [ocp.guess]
    from = "simulation"         # the problem's [control] law flown from [initial_state]
    start = { value = 12.566, unit = "tau" }         # the guess is [start, start + horizon]
                                # from = "circle": radius, axis_elevation, cone_angle,
                                # ground_speed, rotation, start_angle, axis_azimuth,
                                # angle_of_attack, rotor_speed (on-board rotors; "rpm" allowed)
                                # from = "figure_eight": the same keys with half_width and
                                # half_height (azimuth and elevation amplitudes) for cone_angle
    [[ocp.objective]]
    term = "mean_output"; output = "line_pull"; projection = [-1, 0, 0]; sense = "max"
    weight = 1e-3               # every other key is an option of the term
    [[ocp.bounds]]
    name = "bar_angle"; lower = { value = -8, unit = "deg" }; upper = { value = 8, unit = "deg" }
    [[ocp.waypoints]]
    fraction = 0.5; name = "varphi"; upper = { value = -0.2, unit = "rad" }
    [ocp.collocation]            intervals, degree, scheme
    [ocp.solver]                 max_iter, tol, acceptable_tol, print_level, linear_solver,
                                 mu_strategy ("adaptive" or IPOPT's default "monotone"),
                                 threads (evaluating the derivative blocks; default 1),
                                 compile = true (C kernels for the derivatives, cached),
                                 blas_threads (of MUMPS' BLAS; default 1, 0 = all cores)
                                 ordering (MUMPS: "metis" default, "amd", "auto", ...)
    [ocp.solver.ipopt]           any other IPOPT option by its own name
    [ocp.homotopy]               stages = [0.0, 1.0], tracking_weight = 1.0,
                                 release_horizon = true (hold a free horizon, then free it),
                                 warm_start = true (later stages start from the multipliers),
                                 coarse_intervals = 20 (run the stages on a coarser uniform
                                 grid, then continue on the declared one, warm-started)
    [ocp.refinement]             passes = 2 (re-solve on split intervals, see ocp.refine),
                                 tolerance = 1e-4 (interval re-simulation mismatch),
                                 max_split = 4, max_intervals = 1000,
                                 hold_controls = false (true: split the state intervals
                                 only, the decisions stay on the declared grid),
                                 split_target = 1.0 (count the parts for this fraction
                                 of the tolerance)
    [ocp.expected]               objective = 139.4, rel_tol = 0.01 (regression tests)
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..checks import MAX_DEGREE, MAX_INTERVALS, MAX_REFINE_PASSES, ArgumentError, integer
from ..exceptions import ProblemError
from ..model import Model
from ..parameters import UNIT_ALTERNATIVES
from ..quantities import quantity
from ..toml_reader import Reader, time_value
from .chains import ControlChains
from .orbit_guess import CircularOrbit, FigureEightOrbit, Orbit, orbit_states, periodic_sampler
from .spec import (
    DYNAMICS_FORMS,
    MUMPS_ORDERINGS,
    SCHEMES,
    Bound,
    Collocation,
    Homotopy,
    Horizon,
    OcpSpec,
    Refinement,
    SolverOptions,
    Term,
    Waypoint,
)
from .terms import TERMS

log = logging.getLogger(__name__)

GUESS_SOURCES = ("simulation", "equilibrium", "circle", "figure_eight")
#: the sources that prescribe a crosswind path (:mod:`laksa_ocp.ocp.orbit_guess`)
PATH_SOURCES = ("circle", "figure_eight")


@dataclass(frozen=True)
class GuessSetup:
    """Where the cold start comes from.

    ``source`` ``"simulation"``: the problem's law is flown from its initial state and
    the window ``[start, start + horizon guess]`` (tau) is sampled; ``"equilibrium"``:
    the equilibrium state at every node; ``"circle"`` or ``"figure_eight"``: the
    kinematic path ``circle`` (a loop or a figure-eight,
    :mod:`laksa_ocp.ocp.orbit_guess`), whose period is the horizon guess.
    """

    source: str = "simulation"
    start_tau: float = 0.0
    circle: Orbit | None = None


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

    def with_grid(self, intervals: int | None = None, degree: int | None = None) -> OcpSetup:
        """Same problem on another collocation grid."""
        c = self.spec.collocation
        col = Collocation(
            intervals=intervals or c.intervals, degree=degree or c.degree, scheme=c.scheme, grid=None
        )
        return replace(self, spec=replace(self.spec, collocation=col))


def _allowed_units(q: str) -> dict[str, float]:
    unit = quantity(q).unit
    return UNIT_ALTERNATIVES.get(unit, {unit: 1.0})


def _si(r: Reader, k: str, q: str, default: float) -> float:
    """A value with unit for quantity ``q``, in SI (bare numbers only if dimensionless)."""
    if k not in r.data:
        r.used.add(k)
        return default
    v = r.get(k, (dict, int, float))
    allowed = _allowed_units(q)
    if not isinstance(v, dict):
        if quantity(q).unit == "-":
            return r.number(k)
        raise ProblemError(
            f'give a value with its unit, e.g. {{ value = {v}, unit = "{quantity(q).unit}" }}; '
            f"allowed units: {', '.join(allowed)}",
            file=r.file,
            key=r.key(k),
        )
    sub = Reader(v, r.file, r.key(k))
    val = sub.number("value")
    unit = sub.get("unit", str, choices=tuple(allowed))
    sub.finish()
    return float(val) * allowed[unit]


def _variable_quantity(model: Model, chains: ControlChains, name: str, where: str, r: Reader) -> str:
    if name in model.state_names:
        return model.states[model.state_index(name)].quantity
    if name in model.control_names or name in dict(chains.extra_quantities):
        return chains.quantity(name)
    if name in model.output_names:
        return model.output(name).quantity
    raise ProblemError(
        f"unknown variable '{name}' in {where}; states: {', '.join(model.state_names)}; "
        f"controls: {', '.join(model.control_names)}; outputs: see `laksa-ocp info {model.name}`",
        file=r.file,
        key=r.key("name"),
    )


def read_ocp(r: Reader, model: Model, time_scale: float) -> OcpSetup:
    """Read and validate an ``[ocp]`` table (errors name file and key)."""
    extra = int(r.number("extra_derivatives", 0, minimum=0))
    dynamics = r.get("dynamics", str, "implicit", choices=DYNAMICS_FORMS)
    scale_residuals = r.get("scale_residuals", bool, False)
    chains = ControlChains.of(model, extra)
    base = [ch[0] for ch in chains.chains]
    periodic = r.get("periodic", bool, True)
    free = r.get("free_controls", list, [])
    for c in free:
        if c not in base:
            raise ProblemError(
                f"'{c}' is not a base control; choose from {', '.join(base)}",
                file=r.file,
                key=r.key("free_controls"),
            )
    fr = r.sub("fixed_controls", {})
    fixed = {}
    for c in list(fr.data):
        if c not in base:
            raise ProblemError(
                f"not a base control; choose from {', '.join(base)}", file=r.file, key=fr.key(c)
            )
        fixed[c] = _si(fr, c, chains.quantity(c), 0.0)
    fr.finish()

    gr = r.sub("guess", {})
    source = gr.get("from", str, "simulation", choices=GUESS_SOURCES)
    circle = _read_path(gr, source) if source in PATH_SOURCES else None
    guess = GuessSetup(source=source, start_tau=time_value(gr, "start", time_scale, 0.0), circle=circle)
    gr.finish()

    hr = r.sub("horizon")
    fixed_T = time_value(hr, "fixed", time_scale, None)
    if fixed_T is not None:
        horizon = Horizon(fixed=fixed_T * time_scale)
        T_guess = fixed_T
    else:
        if circle is not None and "guess" not in hr.data:
            T_guess = circle.period / time_scale
        else:
            T_guess = time_value(hr, "guess", time_scale)
        lo = time_value(hr, "lower", time_scale, 0.0)
        hi = time_value(hr, "upper", time_scale, math.inf)
        if not lo <= T_guess <= hi:
            raise ProblemError("guess outside [lower, upper]", file=r.file, key=hr.key("guess"))
        horizon = Horizon(lower=lo * time_scale, upper=hi * time_scale, guess=T_guess * time_scale)
    hr.finish()

    phase_fix, phase_from_guess = None, False
    if "phase_fix" in r.data:
        pr = r.sub("phase_fix")
        state = pr.get("state", str, choices=tuple(model.state_names + chains.state_names))
        q = (
            model.states[model.state_index(state)].quantity
            if state in model.state_names
            else chains.quantity(state)
        )
        if pr.data.get("value") == "guess":
            pr.used.add("value")
            phase_fix, phase_from_guess = (state, 0.0), True
        else:
            phase_fix = (state, _si(pr, "value", q, 0.0))
        pr.finish()

    wr = r.sub("windings", {})
    windings = {}
    for name in list(wr.data):
        if name not in model.state_names:
            raise ProblemError(
                f"unknown state; states: {', '.join(model.state_names)}", file=r.file, key=wr.key(name)
            )
        windings[name] = int(wr.get(name, int))
    wr.finish()

    terms = []
    for k, entry in enumerate(r.get("objective", list)):
        tr = Reader(entry, r.file, r.key(f"objective[{k}]"))
        kind = tr.get("term", str, choices=tuple(sorted(TERMS)))
        weight = tr.number("weight", 1.0)
        sense = tr.get("sense", str, "min", choices=("min", "max"))
        options = {key: val for key, val in entry.items() if key not in ("term", "weight", "sense")}
        for key in ("output", "first", "second"):
            if key in options and options[key] not in model.output_names:
                raise ProblemError(
                    f"unknown output '{options[key]}'; outputs: {', '.join(model.output_names)}",
                    file=r.file,
                    key=tr.key(key),
                )
        _check_projection(tr, model, options)
        terms.append(Term(kind, weight=weight, sense=sense, options=options))
    if not terms:
        raise ProblemError("at least one objective term is needed", file=r.file, key=r.key("objective"))

    bounds = []
    for k, entry in enumerate(r.get("bounds", list, [])):
        br = Reader(entry, r.file, r.key(f"bounds[{k}]"))
        name = br.get("name", str)
        q = _variable_quantity(model, chains, name, "a bound", br)
        comp = br.get("component", int, None)
        lo, hi = _si(br, "lower", q, -math.inf), _si(br, "upper", q, math.inf)
        br.finish()
        if lo > hi:
            raise ProblemError("lower > upper", file=r.file, key=br.key("lower"))
        bounds.append(Bound(name, lo, hi, comp))

    waypoints = []
    for k, entry in enumerate(r.get("waypoints", list, [])):
        wr = Reader(entry, r.file, r.key(f"waypoints[{k}]"))
        name = wr.get("name", str, choices=tuple(model.state_names))
        frac = wr.number("fraction", minimum=0.0)
        q = model.states[model.state_index(name)].quantity
        lo, hi = _si(wr, "lower", q, -math.inf), _si(wr, "upper", q, math.inf)
        wr.finish()
        if frac > 1.0 or lo > hi:
            raise ProblemError(
                "need fraction in [0, 1] and lower <= upper", file=r.file, key=wr.key("fraction")
            )
        waypoints.append(Waypoint(frac, name, lo, hi))

    cr = r.sub("collocation", {})
    n_intervals = _integer(cr, "intervals", 40, 1, MAX_INTERVALS)
    degree = _integer(cr, "degree", 3, 1, MAX_DEGREE)
    try:
        collocation = Collocation(
            intervals=n_intervals, degree=degree, scheme=cr.get("scheme", str, "radau", choices=SCHEMES)
        )
    except ValueError as exc:
        raise ProblemError(str(exc), file=r.file, key=cr.key("degree")) from None
    cr.finish()

    sr = r.sub("solver", {})
    raw = sr.get("ipopt", dict, {})
    for k, v in raw.items():
        if not isinstance(v, (str, int, float)) or isinstance(v, bool):
            raise ProblemError(
                f"IPOPT option values are strings or numbers, got {v!r}",
                file=r.file,
                key=sr.key(f"ipopt.{k}"),
            )
    solver = SolverOptions(
        linear_solver=sr.get("linear_solver", str, "mumps"),
        max_iter=int(sr.number("max_iter", 1000, minimum=1)),
        tol=sr.number("tol", 1e-8, positive=True, minimum=0.0),
        acceptable_tol=sr.number("acceptable_tol", 1e-6, positive=True, minimum=0.0),
        print_level=int(sr.number("print_level", 0, minimum=0)),
        mu_strategy=sr.get("mu_strategy", str, "adaptive", choices=("adaptive", "monotone")),
        threads=int(sr.number("threads", 1, minimum=1)),
        compile=sr.get("compile", bool, False),
        blas_threads=int(sr.number("blas_threads", 1, minimum=0)),
        extra=dict(raw),
        ordering=sr.get("ordering", str, "metis", choices=tuple(MUMPS_ORDERINGS)),
    )
    sr.finish()

    hmr = r.sub("homotopy", {})
    stages = hmr.get("stages", list, [])
    if "stages" in hmr.data and not stages:
        raise ProblemError(
            "an empty list; give the stages ending at 1.0 (e.g. [0.0, 1.0]), or [1.0] to solve directly",
            file=r.file,
            key=hmr.key("stages"),
        )
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in stages):
        raise ProblemError("expected a list of finite numbers in [0, 1]", file=r.file, key=hmr.key("stages"))
    coarse = hmr.number("coarse_intervals", None, minimum=1)
    coarse = None if coarse is None else int(coarse)
    try:
        homotopy = Homotopy(
            stages=tuple(float(s) for s in stages),
            tracking_weight=hmr.number("tracking_weight", 1.0, minimum=0.0),
            release_horizon=hmr.get("release_horizon", bool, False),
            warm_start=hmr.get("warm_start", bool, False),
            coarse_intervals=coarse,
        )
    except (TypeError, ValueError) as exc:
        raise ProblemError(str(exc), file=r.file, key=hmr.key("stages")) from None
    hmr.finish()
    if coarse is not None and collocation.intervals % coarse:
        raise ProblemError(
            f"coarse_intervals = {coarse} must divide [ocp.collocation] intervals = {collocation.intervals}",
            file=r.file,
            key=hmr.key("coarse_intervals"),
        )

    rr = r.sub("refinement", {})
    split_target = rr.number("split_target", 1.0, positive=True, minimum=0.0)
    if split_target > 1.0:
        raise ProblemError(
            f"split_target = {split_target:g} outside (0, 1] (a fraction of the tolerance)",
            file=r.file,
            key=rr.key("split_target"),
        )
    refinement = Refinement(
        passes=_integer(rr, "passes", 0, 0, MAX_REFINE_PASSES),
        tolerance=rr.number("tolerance", 1e-4, positive=True, minimum=0.0),
        max_split=int(rr.number("max_split", 4, minimum=2)),
        max_intervals=int(rr.number("max_intervals", 1000, minimum=1)),
        hold_controls=rr.get("hold_controls", bool, False),
        split_target=split_target,
    )
    rr.finish()

    expected = dict(r.get("expected", dict, {}))
    r.finish()
    spec = OcpSpec(
        horizon=horizon,
        objective=tuple(terms),
        periodic=periodic,
        phase_fix=phase_fix,
        bounds=tuple(bounds),
        waypoints=tuple(waypoints),
        free_controls=tuple(free),
        fixed_controls=fixed,
        collocation=collocation,
        solver=solver,
        homotopy=homotopy,
        refinement=refinement,
        extra_derivatives=extra,
        dynamics=dynamics,
        windings=windings,
        scale_residuals=scale_residuals,
    )
    return OcpSetup(
        spec=spec,
        guess=guess,
        horizon_guess_tau=T_guess,
        phase_from_guess=phase_from_guess,
        expected=expected,
    )


def _check_projection(r: Reader, model: Model, options: dict[str, Any]) -> None:
    """An objective term's ``projection`` (a vector as long as its output) and
    ``component`` (an index of it)."""
    name = options.get("output")
    if name not in model.output_names:
        return
    size = model.output(name).size
    if "projection" in options:
        v = options["projection"]
        ok = isinstance(v, list) and all(
            isinstance(e, (int, float)) and not isinstance(e, bool) and math.isfinite(e) for e in v
        )
        if not ok or len(v) != size:
            raise ProblemError(
                f"expected {size} finite numbers (output '{name}' has {size} components), got {v!r}",
                file=r.file,
                key=r.key("projection"),
            )
    if "component" in options:
        _integer(r, "component", 0, 0, size - 1)


def _integer(r: Reader, k: str, default: int, low: int, high: int) -> int:
    """An integer key within ``[low, high]`` (errors name file and key)."""
    try:
        return integer(r.key(k), r.get(k, (int, float), default), low, high)
    except ArgumentError as exc:
        raise ProblemError(str(exc).split(": ", 1)[1], file=r.file, key=r.key(k)) from None


def _read_path(gr: Reader, source: str) -> Orbit:
    """The ``[ocp.guess]`` keys of a loop or figure-eight cold start (SI after reading)."""
    rotation = gr.get("rotation", str, "positive", choices=("positive", "negative"))
    if source == "figure_eight":
        kind, size = (
            FigureEightOrbit,
            {
                "half_width": _si(gr, "half_width", "angle", math.radians(20.0)),
                "half_height": _si(gr, "half_height", "angle", math.radians(8.0)),
            },
        )
    else:
        kind, size = CircularOrbit, {"cone_angle": _si(gr, "cone_angle", "angle", math.radians(15.0))}
    try:
        return kind(
            axis_elevation=_si(gr, "axis_elevation", "angle", math.radians(30.0)),
            **size,
            ground_speed=_si(gr, "ground_speed", "velocity", 0.0),
            radius=_si(gr, "radius", "length", 0.0),
            rotation=1 if rotation == "positive" else -1,
            start_angle=_si(gr, "start_angle", "angle", 0.0),
            axis_azimuth=_si(gr, "axis_azimuth", "angle", 0.0),
            angle_of_attack=_si(gr, "angle_of_attack", "angle", 0.0),
            rotor_speed=_si(gr, "rotor_speed", "angular_velocity", 0.0),
        )
    except ValueError as exc:
        raise ProblemError(str(exc), file=gr.file, key=gr.key(next(iter(size)))) from None


def sampled_guess(problem: Any, setup: OcpSetup):
    """``sample(tau) -> (x, v)`` over the guess window, and the window's start state.

    ``x`` is the augmented OCP state (model states, then control-chain states) and ``v``
    the chain decisions, both from the problem's law.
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


def _solve_coarse_to_fine(setup: OcpSetup, tr: Any, coarse: int, sample: Any, guess: Any):
    """The homotopy on ``coarse`` uniform intervals, then the declared grid warm-started
    from it (``[ocp.homotopy] coarse_intervals``); if the coarse solve fails, the
    declared grid is solved from the cold start as if no coarse grid were declared."""
    from .collocation import guess_from_samples
    from .refine import grid_continuation
    from .solve import solve

    spec = tr.spec
    coarse_tr = tr.on_grid(replace(spec.collocation, intervals=coarse))
    first = solve(coarse_tr, guess_from_samples(coarse_tr, setup.horizon_guess_tau, sample))
    if first.success:
        return grid_continuation(first, tr.N // coarse)
    log.warning("the coarse grid (%d intervals) failed (%s); solving the declared grid", coarse, first.status)
    sol = solve(tr, guess)
    sol.stats["coarse_start"] = {"intervals": coarse, "status": first.status, "used": False}
    return sol


def solve_problem(
    problem: Any,
    setup: OcpSetup | None = None,
    *,
    intervals: int | None = None,
    degree: int | None = None,
    print_level: int | None = None,
    refine: int | None = None,
):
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

    Returns
    -------
    OcpSolution
        Never raises on a failed solve: ``success`` is false, the last iterate and the
        worst violations are kept.
    """
    from .collocation import Transcription, guess_from_samples
    from .refine import refine as refine_solution
    from .solve import solve

    setup = setup or problem.ocp
    if setup is None:
        raise ProblemError("this problem has no [ocp] section", file=problem.file, key="ocp")
    if intervals or degree:
        setup = setup.with_grid(intervals, degree)
    spec = setup.spec
    if print_level is not None:
        spec = replace(spec, solver=replace(spec.solver, print_level=print_level))
    sample, x_start = sampled_guess(problem, setup)
    tr = Transcription(problem.model, problem.p, spec)
    if setup.phase_from_guess and spec.phase_fix is not None:
        name = spec.phase_fix[0]
        i = tr.state_names.index(name)
        value = float(x_start[i] * tr.si(tr.state_quantity(name)))
        spec = replace(spec, phase_fix=(name, value))
        tr = Transcription(problem.model, problem.p, spec)
    guess = guess_from_samples(tr, setup.horizon_guess_tau, sample)
    coarse = spec.homotopy.coarse_intervals
    if coarse and coarse < tr.N and tr.N % coarse == 0 and spec.collocation.grid is None:
        sol = _solve_coarse_to_fine(setup, tr, coarse, sample, guess)
    else:
        sol = solve(tr, guess)
    sol.problem = problem.name
    passes = spec.refinement.passes if refine is None else int(refine)
    if passes > 0 and sol.success:
        sol = refine_solution(sol, replace(spec.refinement, passes=passes))
    return sol
