"""Branches of a problem: its ``[branch]`` settings and :func:`problem_branch`.

The ``[branch]`` section of a problem file is read by :mod:`laksa_ocp.inputs.branch`
into :class:`BranchSettings` (its format is there).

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

import numpy as np

from .branch_path import HOMOTOPY, homotopy_path, parameter_path, value_of
from .branch_results import Abscissa, Branch, BranchPanel
from .continuation import BranchOptions, continue_equilibria
from .model import Model
from .parameters import ParameterSpec
from .trim import equilibrium


@dataclass(frozen=True)
class BranchSettings:
    """A problem's ``[branch]`` section (see :mod:`laksa_ocp.inputs.branch`).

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


def problem_branch(
    problem,
    parameter: str | None = None,
    start: float | None = None,
    stop: float | None = None,
    *,
    options: BranchOptions | None = None,
    guess: np.ndarray | None = None,
) -> Branch:
    """Branch of equilibria in ``parameter`` from ``start`` to ``stop`` (SI) through
    the problem's own equilibrium, with eigenvalues, folds and Hopf points (see the
    module docstring); also :meth:`Problem.branch <laksa_ocp.problems.Problem.branch>`.

    Parameters
    ----------
    problem
        A :class:`~laksa_ocp.problems.Problem` (``self`` of ``Problem.branch``).
    parameter, start, stop
        Continuation parameter and range (SI): a parameter
        (``"environment.wind_speed"``), a control (``"power_ratio"``) or
        ``"homotopy"``; default the problem's ``[branch]``.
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
