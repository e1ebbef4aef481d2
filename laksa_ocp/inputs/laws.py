"""Readers that turn a ``[control]`` table of a problem file into a control law.

Each law name maps to a reader ``(table, model) -> ControlLaw`` in
:data:`laksa_ocp.registry.LAWS`; :func:`read_law` takes that table.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

from ..exceptions import ProblemError
from ..laws.base import ControlLaw
from ..laws.laksa_kite_flex import CONTROL_TYPES, LAKSA_TARGET_PITCH, PROCEDURES, LaksaKiteFlexLaw
from ..laws.open_loop import ConstantControls, OpenLoop
from ..laws.rate_pid import RatePID
from ..laws.signals import Constant, Signal, Sinusoid, TanhRamp
from ..model import Model
from .toml import Reader, si_value

LawReader = Callable[[Reader, Model], ControlLaw]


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


def _check_controls(r: Reader, model: Model) -> None:
    """Every key of the table ``r`` is a control of ``model``."""
    for name in r.data:
        if name not in model.control_names:
            raise ProblemError(
                f"unknown control; model '{model.name}' has {', '.join(model.control_names)}",
                file=r.file,
                key=r.key(name),
            )


def control_values(r: Reader, model: Model) -> dict[str, float]:
    """Read ``{ <control> = value | { value, unit } }`` in SI."""
    out = {}
    _check_controls(r, model)
    for name in list(r.data):
        out[name] = si_value(r, name, ("-", "rad", "deg", "m", "1/s", "rad/s", "m/s"))
    r.finish()
    return out


def read_law(r: Reader, model: Model, readers: Mapping[str, LawReader]) -> ControlLaw:
    """The control law described by a ``[control]`` table (``law`` names one of
    ``readers``)."""
    law = r.get("law", str, choices=tuple(sorted(readers)))
    return readers[law](r, model)


def read_constant(r: Reader, model: Model) -> ControlLaw:
    values = control_values(r.sub("values", {}), model)
    r.finish()
    return ConstantControls(values)


def read_open_loop(r: Reader, model: Model) -> ControlLaw:
    sigs = r.sub("signals")
    signals = {}
    _check_controls(sigs, model)
    for name in list(sigs.data):
        signals[name] = read_signal(sigs.sub(name))
    sigs.finish()
    r.finish()
    return OpenLoop(signals)


def read_rate_pid(r: Reader, model: Model) -> ControlLaw:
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


def _angle(r: Reader, key: str, default: float) -> float:
    if key not in r.data:
        r.used.add(key)
        return default
    sub = r.sub(key)
    val = sub.number("value")
    unit = sub.get("unit", str, choices=("rad", "deg"))
    sub.finish()
    return math.radians(val) if unit == "deg" else val


def read_laksa_kite_flex(r: Reader, model: Model) -> ControlLaw:
    """``[control] law = "laksa_kite_flex"``: LAKSA's control types (see the class)."""
    if model.name != "kite_flex":
        raise ProblemError("law 'laksa_kite_flex' needs model 'kite_flex'", file=r.file, key=r.key("law"))
    kw: dict = {"type": int(r.get("type", int, choices=CONTROL_TYPES))}
    for k in ("eps_lt", "ome_lt", "ome_eta", "TL", "TC"):
        if k in r.data:
            kw[k] = r.number(k)
        else:
            r.used.add(k)
    kw["eps_eta"] = _angle(r, "eps_eta", 0.0)
    if "motor_torque" in r.data:
        sub = r.sub("motor_torque")
        kw["motor_torque"] = sub.number("value")
        sub.get("unit", str, choices=("N m",))
        sub.finish()
    else:
        r.used.add("motor_torque")
    for k in ("aileron", "rudder", "elevator", "target_pitch"):
        kw[k] = _angle(r, k, LAKSA_TARGET_PITCH if k == "target_pitch" else 0.0)
    eq = r.sub("equilibrium", {})
    kw["equilibrium"] = eq.get("procedure", str, None, choices=PROCEDURES)
    if "rotor_speed" in eq.data:
        sub = eq.sub("rotor_speed")
        val = sub.number("value")
        unit = sub.get("unit", str, choices=("rpm", "rad/s"))
        sub.finish()
        kw["rotor_speed"] = val * 2 * math.pi / 60 if unit == "rpm" else val
    else:
        eq.used.add("rotor_speed")
    eq.finish()
    r.finish()
    try:
        return LaksaKiteFlexLaw(**kw)
    except ValueError as exc:
        raise ProblemError(str(exc), file=r.file, key=r.key("type")) from None
