"""What the estimator fits: measured signals with their noise, and the recorded controls.

A measured signal is a model state (``"theta"``), a model output (``"tension_B+"``) or one
component of a vector output (``"euler_angles[1]"``), compared in SI with a flight-data
column of the same name. Its weight is the inverse of the stated noise standard
deviation, sample by sample; missing samples carry no weight.

The controls of the model are taken from the data as recorded: each control column, or,
for a rate control (``bar_angle_rate``) without a column, the time derivative of a cubic
spline through the recorded control it is the rate of.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import CubicSpline

from ..flight_data import FlightData, FlightDataError, noise_for, noise_sigma
from ..model import Model
from ..quantities import quantity

_COMPONENT = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")

#: noise assumed for a signal whose noise is not stated, by quantity (SI, or "x%")
DEFAULT_NOISE: dict[str, float | str] = {
    "angle": float(np.radians(0.5)),
    "angular_velocity": float(np.radians(1.0)),
    "length": 0.1,
    "velocity": 0.1,
    "acceleration": 0.2,
    "force": "2%",
    "moment": "2%",
    "dimensionless": "2%",
}


@dataclass(frozen=True)
class SignalRef:
    """Where a measured signal sits in the model.

    Attributes
    ----------
    name
        As in the data, e.g. ``"euler_angles[1]"``.
    kind
        ``"state"`` or ``"output"``.
    index
        State index, or output index in :attr:`Model.outputs`.
    component
        Component of a vector output (0 for scalars).
    quantity
        Physical quantity (sets the SI factor).
    """

    name: str
    kind: str
    index: int
    component: int
    quantity: str

    @property
    def unit(self) -> str:
        return quantity(self.quantity).unit


def signal_ref(model: Model, name: str) -> SignalRef:
    """Locate ``name`` among the model's states and outputs.

    Raises
    ------
    KeyError
        When the model has no such state, output or component; the message lists them.
    """
    if name in model.state_names:
        i = model.state_index(name)
        return SignalRef(name, "state", i, 0, model.states[i].quantity)
    m = _COMPONENT.match(name)
    base, comp = (m.group("name"), int(m.group("index"))) if m else (name, 0)
    if base in model.output_names:
        i = model.output_names.index(base)
        v = model.outputs[i]
        if v.size > 1 and not m:
            raise KeyError(f"signal '{name}' is a vector of {v.size}; name a component, e.g. '{name}[0]'")
        if comp >= v.size:
            raise KeyError(f"signal '{base}' has {v.size} components; '{name}' is out of range")
        return SignalRef(name, "output", i, comp, v.quantity)
    raise KeyError(
        f"model '{model.name}' has no state or output '{name}'; states: {', '.join(model.state_names)}; "
        f"outputs: {', '.join(model.output_names)}"
    )


def signal_units(model: Model) -> dict[str, str]:
    """SI unit of every state, output and control name (flight-data column check)."""
    units = {v.name: v.unit for v in model.states}
    units.update({v.name: v.unit for v in model.outputs})
    units.update({v.name: v.unit for v in model.controls})
    return units


@dataclass(frozen=True)
class Measurements:
    """The measured signals on the data's sample grid.

    Attributes
    ----------
    refs
        One :class:`SignalRef` per signal.
    values
        Measured values (SI), shape ``(n_samples, n_signals)``; ``nan`` where missing.
    sigma
        Noise standard deviation per sample (SI), same shape; ``inf`` where missing.
    noise
        The stated (or default) noise specification per signal, as given.
    """

    refs: tuple[SignalRef, ...]
    values: np.ndarray
    sigma: np.ndarray
    noise: dict[str, str]

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.refs]

    @property
    def weights(self) -> np.ndarray:
        """``1/sigma`` (0 where missing)."""
        return np.where(np.isfinite(self.values), 1.0 / self.sigma, 0.0)

    @property
    def n_observed(self) -> int:
        return int(np.isfinite(self.values).sum())


def measurements(
    model: Model,
    data: FlightData,
    signals: Sequence[str],
    noise: Mapping[str, float | str] | None = None,
) -> Measurements:
    """Measured values and weights of ``signals``.

    ``noise`` maps a signal (or the base name of a vector signal) to its standard
    deviation (see :func:`laksa_ocp.flight_data.noise_sigma`); a signal without one takes
    :data:`DEFAULT_NOISE` for its quantity.
    """
    if not signals:
        raise ValueError("give at least one measured signal")
    noise = dict(noise or {})
    refs, cols, sig, used = [], [], [], {}
    for name in signals:
        ref = signal_ref(model, name)
        if name not in data:
            raise FlightDataError(
                f"no column for measured signal '{name}'; columns: {', '.join(data.names)}",
                file=data.source or None,
                key=name,
            )
        values = data[name]
        if not np.isfinite(values).any():
            raise FlightDataError("the column has no samples", file=data.source or None, key=name)
        entry = noise_for(name, noise)
        spec = entry[1] if entry else DEFAULT_NOISE.get(ref.quantity, "2%")
        s = noise_sigma(spec, values, ref.unit, key=name)
        refs.append(ref)
        cols.append(values)
        sig.append(np.where(np.isfinite(values), s, np.inf))
        used[name] = str(spec) if entry else f"{spec} (default for {ref.quantity})"
    unknown = [k for k in noise if not any(noise_for(n, {k: 0}) for n in signals)]
    if unknown:
        raise KeyError(f"noise given for signal(s) not measured: {', '.join(unknown)}")
    return Measurements(tuple(refs), np.column_stack(cols), np.column_stack(sig), used)


def measurement_function(model: Model, refs: Sequence[SignalRef]) -> ca.Function:
    """``Function(tau, y, u, p) -> values`` of the measured signals in SI (SX)."""
    tau = ca.SX.sym("tau")
    y = ca.SX.sym("y", model.n_states)
    u = ca.SX.sym("u", model.n_controls)
    p = ca.SX.sym("p", model.n_parameters)
    outs = model.output_function(tau, y, u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    L, T, F = model.scales(p)
    vals = []
    for r in refs:
        base = y[r.index] if r.kind == "state" else outs[r.index][r.component]
        vals.append(base * quantity(r.quantity).scale(L, T, F))
    return ca.Function("measured", [tau, y, u, p], [ca.vertcat(*vals)], ["tau", "y", "u", "p"], ["h"])


def recorded_controls(
    model: Model, data: FlightData, fixed: Mapping[str, float] | None = None
) -> tuple[np.ndarray, dict[str, str]]:
    """The model's controls (SI) at the data's sample times, shape ``(n, n_controls)``.

    Each control comes from its column (gaps filled linearly), else from ``fixed`` (a
    constant in SI), else, for a rate control, from the derivative of a cubic spline
    through the control it is the rate of.

    Returns
    -------
    values, origin
        The controls and, per control, where it came from (``"data"``, ``"fixed"``,
        ``"derivative of <name>"``).

    Raises
    ------
    FlightDataError
        When a control is neither in the data, nor fixed, nor a rate of one that is.
    """
    fixed = dict(fixed or {})
    t = data.time
    values: dict[str, np.ndarray] = {}
    origin: dict[str, str] = {}

    def resolve(name: str) -> np.ndarray:
        if name in values:
            return values[name]
        c = model.controls[model.control_index(name)]
        if name in data and np.isfinite(data[name]).sum() >= 2:
            col = data[name]
            ok = np.isfinite(col)
            values[name] = np.interp(t, t[ok], col[ok])
            origin[name] = "data" if ok.all() else "data (gaps filled linearly)"
        elif name in fixed:
            values[name] = np.full(t.size, float(fixed[name]))
            origin[name] = "fixed"
        elif c.derivative_of is not None:
            parent = resolve(c.derivative_of)
            values[name] = CubicSpline(t, parent)(t, 1)
            origin[name] = f"derivative of {c.derivative_of}"
        else:
            raise FlightDataError(
                f"the model's control '{name}' [{c.unit}] is not recorded (no column) and not fixed",
                file=data.source or None,
                key=name,
            )
        return values[name]

    for k in fixed:
        model.control_index(k)  # raises KeyError naming the model's controls
    out = np.column_stack([resolve(c.name) for c in model.controls])
    return out, origin
