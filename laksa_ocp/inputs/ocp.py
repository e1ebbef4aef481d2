"""The ``[ocp]`` section of a problem file: an optimal-control problem declared in TOML.

Format (every key is checked; values with units are ``{ value = x, unit = "u" }`` in the
variable's SI unit, or ``deg``/``deg/s`` for angles and angular rates)::

    [ocp]
    periodic = true
    extra_derivatives = 1       # the model's highest control rates become states
    dynamics = "explicit"       # collocate the ODE instead of E(y) ydot = f (default "implicit")
    scale_residuals = true      # balance the implicit residual rows by their inertia
    windings = { psi = -1 }     # angles that turn over the horizon: x(T) = x(0) + 2 pi n
    half_period_mirror = ["varphi", "eta"]  # x(T/2) = x(0) with these states' sign flipped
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
                                # from = "reduced_model": problem (a reduced model's problem,
                                # solved first), lift_curve = [a, b] (C_L = a + b alpha)
    [[ocp.objective]]
    term = "mean_output"; output = "line_pull"; projection = [-1, 0, 0]; sense = "max"
    weight = 1e-3               # every other key is an option of the term (checked)
    [[ocp.bounds]]
    name = "bar_angle"; lower = { value = -8, unit = "deg" }; upper = { value = 8, unit = "deg" }
    [[ocp.waypoints]]
    fraction = 0.5; name = "varphi"; upper = { value = -0.2, unit = "rad" }
    [ocp.collocation]            the keys of laksa_ocp.ocp.spec.Collocation
    [ocp.solver]                 the keys of laksa_ocp.ocp.spec.SolverOptions
    [ocp.solver.ipopt]           any other IPOPT option by its own name
    [ocp.homotopy]               the keys of laksa_ocp.ocp.spec.Homotopy
    [ocp.refinement]             the keys of laksa_ocp.ocp.spec.Refinement
    [ocp.multistart]             the keys of laksa_ocp.ocp.multistart.Multistart (several
                                 cold starts, the best kept)
    [ocp.expected]               objective = 139.4, rel_tol = 0.01 (regression tests)

The keys of each block, with their types, defaults, ranges and descriptions, are those
of its dataclass (:func:`laksa_ocp.options.keys`); a term's options are those of its
registered options class (:data:`laksa_ocp.ocp.terms.TERMS`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from ..exceptions import ProblemError
from ..model import Model
from ..ocp.chains import ControlChains
from ..ocp.multistart import Multistart
from ..ocp.orbit_guess import CircularOrbit, FigureEightOrbit, Orbit
from ..ocp.problem_setup import GUESS_SOURCES, PATH_SOURCES, GuessSetup, OcpSetup
from ..ocp.reduced_start import ReducedStart
from ..ocp.spec import (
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
from ..ocp.terms import TERMS, term_options
from ..options import default_of
from ..quantities import quantity
from .parameters import UNIT_ALTERNATIVES
from .schema import read_block, read_fields
from .toml import Reader, time_value


def _allowed_units(q: str) -> dict[str, float]:
    unit = quantity(q).unit
    return UNIT_ALTERNATIVES.get(unit, {unit: 1.0})


def si_quantity(r: Reader, k: str, q: str, default: float) -> float:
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


def _controls(r: Reader, chains: ControlChains) -> tuple[tuple[str, ...], dict[str, float]]:
    """``free_controls`` and ``fixed_controls`` (SI)."""
    base = [ch[0] for ch in chains.chains]
    free = r.get("free_controls", list, list(default_of(OcpSpec, "free_controls")))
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
        fixed[c] = si_quantity(fr, c, chains.quantity(c), 0.0)
    fr.finish()
    return tuple(free), fixed


def _horizon(r: Reader, time_scale: float, circle: Orbit | None) -> tuple[Horizon, float]:
    """The horizon and its guess (tau)."""
    hr = r.sub("horizon")
    fixed_T = time_value(hr, "fixed", time_scale, None)
    if fixed_T is not None:
        hr.finish()
        return Horizon(fixed=fixed_T * time_scale), fixed_T
    if circle is not None and "guess" not in hr.data:
        T_guess = circle.period / time_scale
    else:
        T_guess = time_value(hr, "guess", time_scale)
    lo = time_value(hr, "lower", time_scale, default_of(Horizon, "lower") / time_scale)
    hi = time_value(hr, "upper", time_scale, default_of(Horizon, "upper"))
    if not lo <= T_guess <= hi:
        raise ProblemError("guess outside [lower, upper]", file=r.file, key=hr.key("guess"))
    hr.finish()
    return Horizon(lower=lo * time_scale, upper=hi * time_scale, guess=T_guess * time_scale), T_guess


def _phase_fix(r: Reader, model: Model, chains: ControlChains) -> tuple[tuple[str, float] | None, bool]:
    """``(state, SI value)`` or ``None``, and whether the value is the guess's."""
    if "phase_fix" not in r.data:
        r.used.add("phase_fix")
        return None, False
    pr = r.sub("phase_fix")
    state = pr.get("state", str, choices=tuple(model.state_names + chains.state_names))
    q = (
        model.states[model.state_index(state)].quantity
        if state in model.state_names
        else chains.quantity(state)
    )
    if pr.data.get("value") == "guess":
        pr.used.add("value")
        pr.finish()
        return (state, 0.0), True
    value = si_quantity(pr, "value", q, 0.0)
    pr.finish()
    return (state, value), False


def _windings(r: Reader, model: Model) -> dict[str, int]:
    wr = r.sub("windings", {})
    windings = {}
    for name in list(wr.data):
        if name not in model.state_names:
            raise ProblemError(
                f"unknown state; states: {', '.join(model.state_names)}", file=r.file, key=wr.key(name)
            )
        windings[name] = int(wr.get(name, int))
    wr.finish()
    return windings


def _half_period_mirror(r: Reader, model: Model, chains: ControlChains) -> tuple[str, ...]:
    names = r.get("half_period_mirror", list, [])
    known = list(model.state_names) + list(chains.state_names)
    for k, name in enumerate(names):
        if name not in known:
            raise ProblemError(
                f"unknown state '{name}'; states: {', '.join(known)}",
                file=r.file,
                key=r.key(f"half_period_mirror[{k}]"),
            )
    if names and not r.data.get("periodic", True):
        raise ProblemError(
            "a half-period mirror needs a periodic problem", file=r.file, key=r.key("half_period_mirror")
        )
    return tuple(names)


def _objective(r: Reader, model: Model) -> tuple[Term, ...]:
    """The ``[[ocp.objective]]`` terms; each term's options checked against its schema."""
    terms = []
    for k, entry in enumerate(r.get("objective", list)):
        tr = Reader(entry, r.file, r.key(f"objective[{k}]"))
        kind = tr.get("term", str, choices=tuple(sorted(TERMS)))
        weight = tr.number("weight", default_of(Term, "weight"))
        sense = tr.get("sense", str, default_of(Term, "sense"), choices=("min", "max"))
        options = {key: val for key, val in entry.items() if key not in ("term", "weight", "sense")}
        term_options(kind, options, where=tr.prefix, file=r.file)  # unknown keys, types, ranges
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
    return tuple(terms)


def _check_projection(r: Reader, model: Model, options: dict[str, Any]) -> None:
    """An objective term's ``projection`` (a vector as long as its output) and
    ``component`` (an index of it)."""
    name = options.get("output")
    if name not in model.output_names:
        return
    size = model.output(name).size
    if "projection" in options and len(options["projection"]) != size:
        raise ProblemError(
            f"expected {size} finite numbers (output '{name}' has {size} components), "
            f"got {options['projection']!r}",
            file=r.file,
            key=r.key("projection"),
        )
    if "component" in options and not options["component"] < size:
        raise ProblemError(
            f"{options['component']} outside [0, {size - 1}] (output '{name}' has {size} components)",
            file=r.file,
            key=r.key("component"),
        )


def _bounds(r: Reader, model: Model, chains: ControlChains) -> tuple[Bound, ...]:
    bounds = []
    for k, entry in enumerate(r.get("bounds", list, [])):
        br = Reader(entry, r.file, r.key(f"bounds[{k}]"))
        name = br.get("name", str)
        q = _variable_quantity(model, chains, name, "a bound", br)
        comp = br.get("component", int, default_of(Bound, "component"))
        lo = si_quantity(br, "lower", q, default_of(Bound, "lower"))
        hi = si_quantity(br, "upper", q, default_of(Bound, "upper"))
        br.finish()
        if lo > hi:
            raise ProblemError("lower > upper", file=r.file, key=br.key("lower"))
        bounds.append(Bound(name, lo, hi, comp))
    return tuple(bounds)


def _waypoints(r: Reader, model: Model) -> tuple[Waypoint, ...]:
    waypoints = []
    for k, entry in enumerate(r.get("waypoints", list, [])):
        wr = Reader(entry, r.file, r.key(f"waypoints[{k}]"))
        name = wr.get("name", str, choices=tuple(model.state_names))
        frac = wr.number("fraction", minimum=0.0)
        q = model.states[model.state_index(name)].quantity
        lo, hi = si_quantity(wr, "lower", q, -math.inf), si_quantity(wr, "upper", q, math.inf)
        wr.finish()
        if frac > 1.0 or lo > hi:
            raise ProblemError(
                "need fraction in [0, 1] and lower <= upper", file=r.file, key=wr.key("fraction")
            )
        waypoints.append(Waypoint(frac, name, lo, hi))
    return tuple(waypoints)


def _solver(r: Reader) -> SolverOptions:
    sr = r.sub("solver", {})
    raw = sr.data.get("ipopt", {})
    for k, v in raw.items() if isinstance(raw, dict) else ():
        if not isinstance(v, (str, int, float)) or isinstance(v, bool):
            raise ProblemError(
                f"IPOPT option values are strings or numbers, got {v!r}",
                file=r.file,
                key=sr.key(f"ipopt.{k}"),
            )
    return read_block(SolverOptions, sr)


def read_ocp(r: Reader, model: Model, time_scale: float) -> OcpSetup:
    """Read and validate an ``[ocp]`` table (errors name file and key)."""
    scalars = read_fields(OcpSpec, r)  # periodic, extra_derivatives, dynamics, scale_residuals
    chains = ControlChains.of(
        model, scalars.get("extra_derivatives", default_of(OcpSpec, "extra_derivatives"))
    )
    free, fixed = _controls(r, chains)

    gr = r.sub("guess", {})
    source = gr.get("from", str, default_of(GuessSetup, "source"), choices=GUESS_SOURCES)
    circle = _read_path(gr, source) if source in PATH_SOURCES else None
    reduced = _read_reduced(gr) if source == "reduced_model" else None
    start = time_value(gr, "start", time_scale, default_of(GuessSetup, "start_tau"))
    gr.finish()
    horizon, T_guess = _horizon(r, time_scale, circle)
    phase_fix, phase_from_guess = _phase_fix(r, model, chains)

    collocation = read_block(Collocation, r.sub("collocation", {}))
    hmr = r.sub("homotopy", {})
    if hmr.data.get("stages", None) == []:
        raise ProblemError(
            "an empty list; give the stages ending at 1.0 (e.g. [0.0, 1.0]), or [1.0] to solve directly",
            file=r.file,
            key=hmr.key("stages"),
        )
    homotopy = read_block(Homotopy, hmr)
    coarse = homotopy.coarse_intervals
    if coarse is not None and collocation.intervals % coarse:
        raise ProblemError(
            f"coarse_intervals = {coarse} must divide [ocp.collocation] intervals = {collocation.intervals}",
            file=r.file,
            key=r.key("homotopy.coarse_intervals"),
        )
    if homotopy.coarse_degree is not None and homotopy.coarse_degree > collocation.degree:
        raise ProblemError(
            f"coarse_degree = {homotopy.coarse_degree} must not exceed [ocp.collocation] degree = "
            f"{collocation.degree} (a lower degree on the way to the declared grid)",
            file=r.file,
            key=r.key("homotopy.coarse_degree"),
        )
    spec = OcpSpec(
        horizon=horizon,
        objective=_objective(r, model),
        phase_fix=phase_fix,
        bounds=_bounds(r, model, chains),
        waypoints=_waypoints(r, model),
        free_controls=free,
        fixed_controls=fixed,
        collocation=collocation,
        solver=_solver(r),
        homotopy=homotopy,
        refinement=read_block(Refinement, r.sub("refinement", {})),
        windings=_windings(r, model),
        half_period_mirror=_half_period_mirror(r, model, chains),
        **scalars,
    )
    multistart = read_block(Multistart, r.sub("multistart", {}))
    expected = dict(r.get("expected", dict, {}))
    r.finish()
    return OcpSetup(
        spec=spec,
        guess=GuessSetup(source=source, start_tau=start, circle=circle, reduced=reduced),
        horizon_guess_tau=T_guess,
        phase_from_guess=phase_from_guess,
        expected=expected,
        multistart=multistart,
    )


def _read_reduced(gr: Reader) -> ReducedStart:
    """The ``[ocp.guess]`` keys of a reduced-model cold start."""
    from .problem import resolve_problem

    name = gr.get("problem", str)
    start = ReducedStart(problem=name, file=None if gr.file is None else str(gr.file))
    path = resolve_problem(start.source())
    if path is None or not path.exists():
        raise ProblemError(
            f"no problem called '{name}' (a bundled name or a TOML path)", file=gr.file, key=gr.key("problem")
        )
    curve = gr.get("lift_curve", list, [0.0, 2 * math.pi])
    if len(curve) != 2 or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in curve):
        raise ProblemError(
            "lift_curve = [a, b] (C_L = a + b alpha, alpha in rad)", file=gr.file, key=gr.key("lift_curve")
        )
    try:
        return replace(start, lift_curve=(float(curve[0]), float(curve[1])))
    except ValueError as exc:
        raise ProblemError(str(exc), file=gr.file, key=gr.key("lift_curve")) from None


def _read_path(gr: Reader, source: str) -> Orbit:
    """The ``[ocp.guess]`` keys of a loop or figure-eight cold start (SI after reading)."""
    rotation = gr.get("rotation", str, "positive", choices=("positive", "negative"))
    kind = FigureEightOrbit if source == "figure_eight" else CircularOrbit

    def si(key: str, q: str, default: float | None = None) -> float:
        return si_quantity(gr, key, q, default_of(kind, key) if default is None else default)

    if kind is FigureEightOrbit:
        size = {
            "half_width": si("half_width", "angle", math.radians(20.0)),
            "half_height": si("half_height", "angle", math.radians(8.0)),
        }
    else:
        size = {"cone_angle": si("cone_angle", "angle", math.radians(15.0))}
    try:
        return kind(
            axis_elevation=si("axis_elevation", "angle", math.radians(30.0)),
            **size,
            ground_speed=si("ground_speed", "velocity", 0.0),
            radius=si("radius", "length", 0.0),
            rotation=1 if rotation == "positive" else -1,
            start_angle=si("start_angle", "angle"),
            axis_azimuth=si("axis_azimuth", "angle"),
            angle_of_attack=si("angle_of_attack", "angle"),
            rotor_speed=si("rotor_speed", "angular_velocity"),
        )
    except ValueError as exc:
        raise ProblemError(str(exc), file=gr.file, key=gr.key(next(iter(size)))) from None
