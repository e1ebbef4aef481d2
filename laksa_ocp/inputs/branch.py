"""The ``[branch]`` section of a problem file: an equilibrium branch
(:func:`laksa_ocp.branch_setup.problem_branch`).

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
    [branch.options]                       the keys of laksa_ocp.continuation.BranchOptions
                                           (initial_step, max_step, min_step,
                                           max_points, tol, max_angle, detect, refine,
                                           compile, ...)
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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from ..branch_path import HOMOTOPY
from ..branch_results import Abscissa, BranchPanel
from ..branch_setup import BranchSettings, parameter_spec
from ..continuation import BranchOptions
from ..exceptions import ProblemError
from ..model import Model
from ..parameters import ParameterSpec
from .parameters import parse_quantity
from .schema import read_block
from .toml import Reader


def _value(r: Reader, k: str, spec: ParameterSpec, default: Any = ...) -> float:
    if k not in r.data and default is not ...:
        r.used.add(k)
        return default
    v = r.get(k, (int, float, dict))
    named = dataclasses.replace(spec, name=r.key(k))
    x = parse_quantity(v, named, file=r.file) if isinstance(v, dict) else float(v)
    return named.check(x, file=r.file)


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
    outputs = r.strings("outputs", None, what="output names")
    if outputs is not None:
        bad = [o for o in outputs if o not in model.output_names]
        if bad:
            raise ProblemError(
                f"unknown output(s) {bad}; allowed: {', '.join(model.output_names)}",
                file=r.file,
                key=r.key("outputs"),
            )
    abscissa = _abscissa(r.sub("abscissa"), model) if "abscissa" in r.data else None
    options = read_block(BranchOptions, r.sub("options", {}))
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
        signals = pr.strings("signals", what="signal names", nonempty=True)
        plots.append(BranchPanel(pr.get("name", str), signals, pr.get("title", str, "")))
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
