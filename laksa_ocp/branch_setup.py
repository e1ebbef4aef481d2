"""Branches of a problem: the ``[branch]`` section and :func:`problem_branch`.

A problem file (typically one that ``extends`` an existing problem) may carry::

    [branch]
    parameter = "environment.wind_speed"   a parameter (dotted name), a control of the
                                           model (e.g. "power_ratio"), or "homotopy"
    start = 3.0                            SI value of the parameter, or
    stop = { value = 15.0, unit = "m/s" }  a value with one of its units (deg for rad...)
                                           (homotopy: default 0 and 1)
    n_eigenvalues = 4                      leading eigenvalues tabulated
    outputs = ["altitude", "alpha"]        outputs in the table (default: all)
    abscissa = { name = "line_length_difference", unit = "m",
                 terms = { "line_length_A+" = 1.0, "line_length_A-" = -1.0 } }
                                           optional plotting axis: a linear combination
                                           of scalar outputs (also tabulated)
    [branch.options]                       any field of BranchOptions (initial_step,
                                           max_step, min_step, max_points, tol,
                                           max_angle, detect, refine, compile, ...)
    [branch.homotopy]                      parameter = "homotopy" only: the start set
    "tether_2.natural_length" = { value = 100.0, unit = "m" }   (lam = 0; the problem's
                                           own parameters are lam = 1); same format as
                                           [model.set]
    [branch.homotopy_controls]             controls at lam = 0 (SI, same format as
    kite1_delta_a = { value = 0.0, unit = "deg" }   [control.values]); default the
                                           problem's
    [[branch.plots]]                       panels: name, signals (states, outputs
    name = "altitude"                      "name[k]", "max_real_eigenvalue"), title
    signals = ["altitude"]

The branch passes through the problem's own equilibrium
(:meth:`~laksa_ocp.problems.Problem.equilibrium` with ``laksa_quirk = false``, so its
equilibrium procedure applies): when the problem's value of the parameter lies inside
``[start, stop]`` the branch is continued from it to both ends; otherwise it is first
continued (not recorded) to ``start``. A homotopy starts from the equilibrium of the
start set.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .branch_path import HOMOTOPY, homotopy_path, parameter_path, value_of
from .branch_results import Abscissa, Branch, BranchPanel
from .continuation import BranchOptions, continue_equilibria
from .exceptions import ProblemError
from .model import Model
from .parameters import ParameterSpec, parse_quantity
from .toml_reader import Reader


@dataclass(frozen=True)
class BranchSettings:
    """A problem's ``[branch]`` section (see the module docstring).

    Attributes
    ----------
    parameter
        Continuation parameter: a parameter name, a control name or ``"homotopy"``.
    start, stop
        Its range (SI).
    options
        Continuation settings.
    n_eigenvalues
        Leading eigenvalues in the table.
    outputs
        Outputs in the table (``None``: all).
    abscissa
        Optional plotting axis.
    homotopy_parameters, homotopy_controls
        Homotopy start set: parameter overrides and controls (SI).
    plots
        Branch plots (default: :meth:`Branch.default_panels`).
    """

    parameter: str
    start: float
    stop: float
    options: BranchOptions = field(default_factory=BranchOptions)
    n_eigenvalues: int = 4
    outputs: tuple[str, ...] | None = None
    abscissa: Abscissa | None = None
    homotopy_parameters: Mapping[str, float] = field(default_factory=dict)
    homotopy_controls: Mapping[str, float] = field(default_factory=dict)
    plots: tuple[BranchPanel, ...] = ()


def parameter_spec(model: Model, key: str) -> ParameterSpec:
    """Schema entry of a continuation parameter: the parameter's own, a control's
    (unit, no range) or the homotopy's ``[0, 1]``.

    Raises
    ------
    KeyError
        If ``key`` names no parameter or control of the model.
    """
    if key == HOMOTOPY:
        return ParameterSpec(HOMOTOPY, "-", "homotopy from the start set to the problem's", 0.0, 1.0)
    for s in model.parameters:
        if s.name == key:
            return s
    if key in model.control_names:
        c = model.controls[model.control_index(key)]
        return ParameterSpec(key, c.unit, c.description)
    raise KeyError(
        f"'{key}' is neither a parameter nor a control of model '{model.name}' (nor '{HOMOTOPY}'); "
        f"parameters: {', '.join(model.parameter_names)}; controls: {', '.join(model.control_names)}"
    )


def _value(r: Reader, k: str, spec: ParameterSpec, default: Any = ...) -> float:
    if k not in r.data and default is not ...:
        r.used.add(k)
        return default
    v = r.get(k, (int, float, dict))
    named = dataclasses.replace(spec, name=r.key(k))
    x = parse_quantity(v, named, file=r.file) if isinstance(v, dict) else float(v)
    return named.check(x, file=r.file)


def _options(r: Reader) -> BranchOptions:
    fields = {f.name: f for f in dataclasses.fields(BranchOptions)}
    kw: dict[str, Any] = {}
    for k in r.data:
        if k not in fields:
            raise ProblemError(f"unknown option; allowed: {', '.join(fields)}", file=r.file, key=r.key(k))
        default = fields[k].default
        if isinstance(default, bool):
            kw[k] = r.get(k, bool)
        elif isinstance(default, int):
            kw[k] = int(r.number(k, minimum=1))
        elif isinstance(default, float):
            kw[k] = r.number(k, minimum=0.0, positive=k != "tau0" and k != "imag_tol")
        else:
            v = r.get(k, list)
            if not all(isinstance(e, str) for e in v):
                raise ProblemError("expected a list of strings", file=r.file, key=r.key(k))
            kw[k] = tuple(v)
    try:
        return BranchOptions(**kw)
    except ValueError as exc:
        raise ProblemError(str(exc), file=r.file, key=r.prefix) from None


def _overrides(r: Reader, specs: Mapping[str, ParameterSpec], what: str) -> dict[str, float]:
    out = {}
    for k in r.data:
        entry = r.get(k, dict)
        if k not in specs:
            raise ProblemError(f"unknown {what}; allowed: {', '.join(specs)}", file=r.file, key=r.key(k))
        spec = dataclasses.replace(specs[k], name=r.key(k))
        out[k] = spec.check(parse_quantity(entry, spec, file=r.file), file=r.file)
    return out


def read_branch(r: Reader, model: Model) -> BranchSettings:
    """Read a ``[branch]`` section (see the module docstring)."""
    key = r.get("parameter", str)
    try:
        spec = parameter_spec(model, key)
    except KeyError as exc:
        raise ProblemError(str(exc).strip("\"'"), file=r.file, key=r.key("parameter")) from None
    homotopy = key == HOMOTOPY
    start = _value(r, "start", spec, 0.0 if homotopy else ...)
    stop = _value(r, "stop", spec, 1.0 if homotopy else ...)
    if start == stop:
        raise ProblemError("start and stop must differ", file=r.file, key=r.key("stop"))
    n_eig = int(r.number("n_eigenvalues", min(4, model.n_states), minimum=0))
    if n_eig > model.n_states:
        raise ProblemError(f"at most {model.n_states} eigenvalues", file=r.file, key=r.key("n_eigenvalues"))
    outputs = None
    if "outputs" in r.data:
        outputs = tuple(r.get("outputs", list))
        bad = [o for o in outputs if o not in model.output_names]
        if bad:
            raise ProblemError(
                f"unknown output(s) {bad}; allowed: {', '.join(model.output_names)}",
                file=r.file,
                key=r.key("outputs"),
            )
    abscissa = _abscissa(r.sub("abscissa"), model) if "abscissa" in r.data else None
    options = _options(r.sub("options")) if "options" in r.data else BranchOptions()
    hp: dict[str, float] = {}
    hc: dict[str, float] = {}
    for k in ("homotopy", "homotopy_controls"):
        if k in r.data and not homotopy:
            raise ProblemError(f"only with parameter = '{HOMOTOPY}'", file=r.file, key=r.key(k))
    if homotopy:
        hp = _overrides(r.sub("homotopy", {}), {s.name: s for s in model.parameters}, "parameter")
        controls = {c.name: ParameterSpec(c.name, c.unit, c.description) for c in model.controls}
        hc = _overrides(r.sub("homotopy_controls", {}), controls, "control")
        if not hp and not hc:
            raise ProblemError(
                "a homotopy needs a start set [branch.homotopy]", file=r.file, key=r.key("homotopy")
            )
    plots = []
    for i, entry in enumerate(r.get("plots", list, [])):
        pr = Reader(entry, r.file, f"{r.key('plots')}[{i}]")
        signals = pr.get("signals", list)
        if not signals or not all(isinstance(s, str) for s in signals):
            raise ProblemError(
                "expected a non-empty list of signal names", file=r.file, key=pr.key("signals")
            )
        plots.append(BranchPanel(pr.get("name", str), tuple(signals), pr.get("title", str, "")))
        pr.finish()
    r.finish()
    return BranchSettings(key, start, stop, options, n_eig, outputs, abscissa, hp, hc, tuple(plots))


def _abscissa(r: Reader, model: Model) -> Abscissa:
    tr = r.sub("terms")
    terms = {}
    for k in tr.data:
        if k not in model.output_names or model.output(k).size != 1:
            raise ProblemError("not a scalar output of the model", file=r.file, key=tr.key(k))
        terms[k] = tr.number(k)
    tr.finish()
    if not terms:
        raise ProblemError("expected at least one output", file=r.file, key=r.key("terms"))
    a = Abscissa(r.get("name", str), r.get("unit", str), terms)
    r.finish()
    return a


def problem_branch(
    problem,
    parameter: str | None = None,
    start: float | None = None,
    stop: float | None = None,
    *,
    options: BranchOptions | None = None,
    guess: np.ndarray | None = None,
) -> Branch:
    """The branch of a problem's equilibria (see the module docstring).

    Parameters
    ----------
    problem
        A :class:`~laksa_ocp.problems.Problem`.
    parameter, start, stop
        Continuation parameter and range (SI); default the problem's ``[branch]``.
    options
        Continuation settings; default the section's.
    guess
        Initial state of the problem's own equilibrium (default the model's guess).

    Raises
    ------
    ValueError
        For a missing or invalid parameter or range.
    ConvergenceError
        When the problem's own equilibrium is not found or the branch through it does
        not reach ``start``.
    """
    model = problem.model
    settings: BranchSettings | None = problem.branch_settings
    if parameter is None:
        if settings is None:
            raise ValueError(
                f"problem '{problem.name}' has no [branch] section: give the parameter and range"
            )
        parameter = settings.parameter
    elif settings is not None and parameter != settings.parameter:
        settings = dataclasses.replace(settings, parameter=parameter, abscissa=None, plots=())
    spec = parameter_spec(model, parameter)
    homotopy = parameter == HOMOTOPY
    same = settings is not None and settings.parameter == parameter
    if start is None:
        start = settings.start if same else (0.0 if homotopy else None)
    if stop is None:
        stop = settings.stop if same else (1.0 if homotopy else None)
    if start is None or stop is None:
        raise ValueError(f"give the range of '{parameter}' (start and stop)")
    start, stop = spec.check(float(start)), spec.check(float(stop))
    options = options or (settings.options if settings is not None else BranchOptions())
    if homotopy:
        if not same or not (settings.homotopy_parameters or settings.homotopy_controls):
            raise ValueError("a homotopy needs its start set ([branch.homotopy] of the problem)")
        start_params = problem.parameters.replace(dict(settings.homotopy_parameters))
        p_start = start_params.vector()
        controls = {**problem.law.frozen_controls(model), **settings.homotopy_controls}
        u_start = model.control_vector(controls, p_start)
        from .trim import equilibrium

        eq = equilibrium(model, p_start, u_start, guess, tau0=options.tau0, options=problem.trim_options)
        u_end = problem.equilibrium_controls(laksa_quirk=False, tau0=options.tau0)
        path = homotopy_path(model, p_start, u_start, problem.p, u_end)
        origin = 0.0
    else:
        eq = problem.equilibrium(laksa_quirk=False, guess=guess, tau0=options.tau0)
        path = parameter_path(model, parameter, problem.p, eq.controls)
        origin = value_of(path, model, problem.p, eq.controls)
    branch = continue_equilibria(
        model, path, start, stop, eq.y, origin=origin, options=options, meta={"problem": problem.name}
    )
    if same:
        branch.abscissa = settings.abscissa
    return branch
