"""Readers that turn a ``[control]`` table of a problem file into a control law.

Each law name maps to a reader ``(table, model) -> ControlLaw``. Model modules may add
their own laws with :func:`register_law`.
"""

from __future__ import annotations

from collections.abc import Callable

from .control_laws import (
    Constant,
    ConstantControls,
    ControlLaw,
    OpenLoop,
    RatePID,
    Signal,
    Sinusoid,
    TanhRamp,
)
from .exceptions import ProblemError
from .model import Model
from .toml_reader import Reader, si_value

LawReader = Callable[[Reader, Model], ControlLaw]
LAW_READERS: dict[str, LawReader] = {}


def register_law(name: str) -> Callable[[LawReader], LawReader]:
    """Decorator registering a reader for ``law = "<name>"``."""

    def deco(fn: LawReader) -> LawReader:
        LAW_READERS[name] = fn
        return fn

    return deco


def read_signal(r: Reader) -> Signal:
    shape = r.get("shape", str, choices=("constant", "tanh_ramp", "sinusoid"))
    value_units = ("-", "rad", "deg", "m")
    if shape == "constant":
        s: Signal = Constant(si_value(r, "value", value_units))
    elif shape == "tanh_ramp":
        if "rise" in r.data and not si_value(r, "rise", ("s",)) > 0:
            raise ProblemError(
                "the rise time must be > 0 s (a step at t = start otherwise)", file=r.file, key=r.key("rise")
            )
        s = TanhRamp(
            initial=si_value(r, "initial", value_units),
            final=si_value(r, "final", value_units),
            start=si_value(r, "start", ("s",)),
            rise=si_value(r, "rise", ("s",)),
        )
    else:
        s = Sinusoid(
            amplitude=si_value(r, "amplitude", value_units),
            omega=si_value(r, "omega", ("rad/s",)),
            offset=si_value(r, "offset", value_units, 0.0),
            phase=si_value(r, "phase", ("rad", "deg"), 0.0),
        )
    r.finish()
    return s


def control_values(r: Reader, model: Model) -> dict[str, float]:
    """Read ``{ <control> = value | { value, unit } }`` in SI."""
    out = {}
    for name in list(r.data):
        if name not in model.control_names:
            raise ProblemError(
                f"unknown control; model '{model.name}' has {', '.join(model.control_names)}",
                file=r.file,
                key=r.key(name),
            )
        out[name] = si_value(r, name, ("-", "rad", "deg", "m", "1/s", "rad/s", "m/s"))
    r.finish()
    return out


def read_law(r: Reader, model: Model) -> ControlLaw:
    """The control law described by a ``[control]`` table."""
    law = r.get("law", str, choices=tuple(sorted(LAW_READERS)))
    return LAW_READERS[law](r, model)


@register_law("constant")
def _constant(r: Reader, model: Model) -> ControlLaw:
    values = control_values(r.sub("values", {}), model)
    r.finish()
    return ConstantControls(values)


@register_law("open_loop")
def _open_loop(r: Reader, model: Model) -> ControlLaw:
    sigs = r.sub("signals")
    signals = {}
    for name in list(sigs.data):
        if name not in model.control_names:
            raise ProblemError(
                f"unknown control; model '{model.name}' has {', '.join(model.control_names)}",
                file=r.file,
                key=sigs.key(name),
            )
        signals[name] = read_signal(sigs.sub(name))
    sigs.finish()
    r.finish()
    return OpenLoop(signals)


@register_law("rate_pid")
def _rate_pid(r: Reader, model: Model) -> ControlLaw:
    outputs = tuple(model.output_names)
    control = r.get("control", str, choices=tuple(model.control_names))
    gains = r.sub("gains_dimensionless")
    g = (gains.number("i"), gains.number("p"), gains.number("d"))
    gains.finish()
    law = RatePID(
        control=control,
        target=read_signal(r.sub("target")),
        g_i=g[0],
        g_p=g[1],
        g_d=g[2],
        output=r.get("output", str, "position_G", choices=outputs),
        velocity_output=r.get("velocity_output", str, "velocity_G", choices=outputs),
        acceleration_output=r.get("acceleration_output", str, "acceleration_G", choices=outputs),
        component=int(r.get("component", int, 1, choices=(0, 1, 2))),
        fixed=control_values(r.sub("fixed", {}), model),
        state_name=r.get("state_name", str, "nu"),
    )
    r.finish()
    return law
