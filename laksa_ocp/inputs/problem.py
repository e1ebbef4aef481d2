"""Problem files (``problems/*.toml``): model, parameters, law, initial state,
integration span, optimal control, periodic orbit, equilibrium branch.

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
    [ocp]                         an optimal-control problem, see laksa_ocp.inputs.ocp
    [periodic_orbit]              periodic-orbit shooting, see laksa_ocp.inputs.periodic
    [branch]                      an equilibrium branch, see laksa_ocp.inputs.branch
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..checks import ArgumentError, structure_limits
from ..exceptions import ProblemError
from ..laws.base import ControlLaw
from ..laws.open_loop import ConstantControls
from ..model import Model
from ..parameters import ParameterSet
from ..plotting import PANEL_KINDS, Panel, unknown_signal
from ..registry import LAWS, MODELS, build_model, parameter_format
from ..resources import data_dir, model_file
from ..simulate import SimulationOptions
from ..trim import subset_residual_functions
from .branch import read_branch
from .laws import read_law
from .ocp import read_ocp
from .parameters import parse_quantity
from .periodic import read_periodic_settings
from .schema import read_block
from .toml import Reader, read_toml, time_value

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


def resolve_problem(name_or_path: str | Path) -> Path | None:
    """The file of a bundled problem name (``"kite_surf/pull_up"``) or of a TOML path,
    ``None`` if there is none."""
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
    base_path = path.parent / base if base.endswith(".toml") else resolve_problem(base)
    if base_path is None or not base_path.exists():
        raise ProblemError(f"no problem called '{base}'", file=file, key="extends")
    chain = (*_chain, path.resolve())
    if base_path.resolve() in chain:
        raise ProblemError(f"circular extends through '{base}'", file=file, key="extends")
    return merge_tables(read_problem_data(base_path, chain), data)


def _model(r: Reader, path: Path) -> tuple[Model, ParameterSet]:
    """The ``[model]`` table: the model built with its options, its parameters."""
    file = str(path)
    model_name = r.get("name", str, choices=tuple(sorted(MODELS)))
    fmt = parameter_format(model_name)
    pfile = r.get("parameters", str, fmt.default_file)
    bundled = "/" not in pfile and not pfile.endswith(".toml")
    ppath = model_file(model_name, pfile) if bundled else path.parent / pfile
    opts = {**fmt.structure_options(ppath), **dict(r.get("options", dict, {}))}
    try:
        structure_limits(model_name, opts)
    except ArgumentError as exc:
        raise ProblemError(str(exc), file=file, key="model.options") from None
    try:
        model = build_model(model_name, **opts)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"invalid model options: {exc}", file=file, key="model.options") from None
    params = fmt.read(ppath, model.parameters)
    overrides = r.get("set", dict, {})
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
    r.finish()
    return model, params


def _equilibrium(r: Reader, model: Model) -> tuple[bool, dict[str, tuple[str, ...]] | None]:
    """``[equilibrium]``: LAKSA's quirk switch and its own unknowns and equations."""
    quirk = r.get("laksa_quirk", bool, False)
    laksa_solve = None
    if "laksa_solve" in r.data:
        ls = r.sub("laksa_solve")
        laksa_solve = {}
        for k in ("free_states", "residuals"):
            laksa_solve[k] = ls.strings(k)
        ls.finish()
        try:
            subset_residual_functions(model, laksa_solve["free_states"], laksa_solve["residuals"])
        except (KeyError, ValueError) as exc:
            raise ProblemError(str(exc).strip("\"'"), file=r.file, key=ls.key("residuals")) from None
    r.finish()
    return quirk, laksa_solve


def _initial_state(r: Reader, n_states: int) -> dict[str, Any]:
    initial: dict[str, Any] = {
        "from": r.get("from", str, "equilibrium", choices=("equilibrium", "laksa_state"))
    }
    if initial["from"] == "laksa_state":
        vec = r.get("laksa_state", list)
        if len(vec) != n_states or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in vec
        ):
            raise ProblemError(
                f"expected a list of {n_states} numbers", file=r.file, key=r.key("laksa_state")
            )
        bad = [i for i, v in enumerate(vec) if not math.isfinite(v)]
        if bad:
            raise ProblemError(f"entries {bad} are not finite numbers", file=r.file, key=r.key("laksa_state"))
        initial["laksa_state"] = [float(v) for v in vec]
    r.finish()
    return initial


def signal_sizes(model: Model, law: ControlLaw) -> dict[str, int]:
    """Every signal of a trajectory of ``model`` closed by ``law`` (states, law states,
    controls, outputs) and its number of components."""
    sizes = {n: 1 for n in (*model.state_names, *law.state_names, *model.control_names)}
    sizes.update({v.name: v.size for v in model.outputs})
    return sizes


def _plots(root: Reader, sizes: dict[str, int]) -> list[Panel]:
    plots = []
    for k, entry in enumerate(root.get("plots", list, [])):
        pr = Reader(entry, root.file, f"plots[{k}]")
        names = pr.strings("signals", what="signal names", nonempty=True)
        kind = pr.get("kind", str, "time", choices=PANEL_KINDS)
        for n in names:
            why = unknown_signal(n, sizes)
            if why and not (kind == "wind_window" and sizes.get(n) == 3):  # a position vector
                raise ProblemError(
                    f"{why}; signals: {', '.join(sizes)}", file=root.file, key=pr.key("signals")
                )
        plots.append(Panel(pr.get("name", str), names, pr.get("title", str, ""), kind))
        pr.finish()
    return plots


def read_problem(path: Path, defaults: dict[str, Any]) -> dict[str, Any]:
    """The fields of a :class:`~laksa_ocp.problems.Problem` read from the file ``path``
    (``defaults``: the Problem's own defaults of the fields a file may leave out).

    Raises
    ------
    ProblemError
        For an invalid file (the message names file and key).
    """
    file = str(path)
    data = read_problem_data(path)
    for k in data:
        if k not in SECTIONS:
            raise ProblemError(f"unknown section; allowed: {', '.join(SECTIONS)}", file=file, key=k)
    root = Reader(data, file, "")
    about = root.get("about", dict, {})
    model, params = _model(root.sub("model"), path)
    law: ControlLaw = read_law(root.sub("control"), model, LAWS) if "control" in data else ConstantControls()
    quirk, laksa_solve = _equilibrium(root.sub("equilibrium", {}), model)
    initial = _initial_state(root.sub("initial_state", {}), model.n_states + len(law.state_names))
    T = model.reference_scales(params.vector())[1]
    sr = root.sub("simulation", {})
    tau_end = time_value(sr, "end", T, defaults["tau_end"], positive=True)
    tau_step = time_value(sr, "step", T, defaults["tau_step"], positive=True)
    sim_opts = read_block(SimulationOptions, sr)
    return {
        "model": model,
        "parameters": params,
        "law": law,
        "file": file,
        "about": dict(about),
        "laksa_quirk": quirk,
        "laksa_solve": laksa_solve,
        "initial": initial,
        "tau_end": tau_end,
        "tau_step": tau_step,
        "sim_options": sim_opts,
        "expected": dict(root.get("expected", dict, {})),
        "plots": _plots(root, signal_sizes(model, law)),
        "ocp": read_ocp(root.sub("ocp"), model, T) if "ocp" in data else None,
        "periodic": read_periodic_settings(root.sub("periodic_orbit"), T)
        if "periodic_orbit" in data
        else None,
        "branch_settings": read_branch(root.sub("branch"), model) if "branch" in data else None,
    }
