"""Result objects: named access, SI units, interpolation, open-format save/load.

Files are ``.npz`` archives of plain arrays plus one JSON metadata entry (names, units,
descriptions); they load with ``allow_pickle=False`` in any NumPy-capable tool.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import ResultFileError
from .output import json_ready, replacing
from .physical import physical_warnings

FORMAT_VERSION = 1


@dataclass
class Trajectory:
    """A simulated trajectory.

    Attributes
    ----------
    tau
        Dimensionless time, shape ``(nt,)``.
    y
        Closed-loop state in LAKSA's order and scaling, shape ``(nt, nx)``.
    state_names
        Names of the columns of ``y``.
    time_scale
        Seconds per unit of ``tau``.
    signals
        Named SI series: states, controls and model outputs, each ``(nt,)`` or
        ``(nt, k)``.
    units, descriptions
        Per signal.
    status
        ``"completed"``, ``"ground_contact"``, ``"non_finite"``, ``"integrator_failure"``,
        ``"step_collapse"`` or ``"time_limit"``.
    message
        Human-readable report of how the integration ended.
    meta
        Free metadata (problem name, integrator settings, timings...).
    warnings
        Physically impossible findings along the trajectory (compressive lines, the
        vehicle below ground, non-finite values; see :mod:`laksa_ocp.physical`); empty
        when there is none.
    """

    tau: np.ndarray
    y: np.ndarray
    state_names: list[str]
    time_scale: float
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    descriptions: dict[str, str] = field(default_factory=dict)
    status: str = "completed"
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)

    @property
    def t(self) -> np.ndarray:
        """Physical time [s]."""
        return self.tau * self.time_scale

    @property
    def completed(self) -> bool:
        """The integration reached its end time."""
        return self.status == "completed"

    @property
    def plausible(self) -> bool:
        """No physically impossible finding (:attr:`warnings` is empty)."""
        return not self.warnings

    @property
    def names(self) -> list[str]:
        return list(self.signals)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal '{name}'; available: {', '.join(self.signals)}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    def __len__(self) -> int:
        return len(self.tau)

    def at(self, t: float | np.ndarray) -> dict[str, np.ndarray]:
        """All signals linearly interpolated at physical time(s) ``t`` [s]."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = {}
        for k, v in self.signals.items():
            if v.ndim == 1:
                out[k] = np.interp(tt, self.t, v)
            else:
                out[k] = np.stack([np.interp(tt, self.t, v[:, j]) for j in range(v.shape[1])], axis=1)
            if np.ndim(t) == 0:
                out[k] = out[k][0]
        return out

    def to_dataframe(self):
        """A :class:`pandas.DataFrame` (vector signals split into ``name[i]`` columns)."""
        import pandas as pd  # optional dependency

        cols: dict[str, np.ndarray] = {"t": self.t}
        for k, v in self.signals.items():
            if v.ndim == 1:
                cols[k] = v
            else:
                for j in range(v.shape[1]):
                    cols[f"{k}[{j}]"] = v[:, j]
        return pd.DataFrame(cols)

    # -- persistence -----------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` file (arrays + JSON metadata, no pickle)."""
        path = Path(path)
        meta = {
            "format": "laksa-ocp trajectory",
            "version": FORMAT_VERSION,
            "state_names": self.state_names,
            "time_scale": self.time_scale,
            "units": self.units,
            "descriptions": self.descriptions,
            "status": self.status,
            "message": self.message,
            "signal_names": list(self.signals),
            "meta": self.meta,
            "warnings": list(self.warnings),
        }
        arrays = {f"signal/{k}": np.asarray(v) for k, v in self.signals.items()}
        path = path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")
        metadata = np.frombuffer(json.dumps(json_ready(meta), allow_nan=False).encode(), dtype=np.uint8)
        # written beside the target and renamed: an interrupted save leaves the old file
        with replacing(path) as f:
            np.savez_compressed(f, tau=self.tau, y=self.y, metadata=metadata, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Trajectory:
        """Read a file written by :meth:`save`.

        Raises
        ------
        ResultFileError
            If the file is missing, truncated, corrupt or not a laksa-ocp trajectory (the
            message names the file and what is missing).
        """
        path = Path(path)
        try:
            with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as data:
                if "metadata" not in data.files:
                    raise ResultFileError(f"{path}: not a laksa-ocp trajectory (no 'metadata' entry)")
                meta = json.loads(bytes(data["metadata"]).decode())
                if not isinstance(meta, dict) or meta.get("format") != "laksa-ocp trajectory":
                    raise ResultFileError(f"{path}: not a laksa-ocp trajectory (metadata format)")
                missing = [k for k in ("tau", "y") if k not in data.files]
                missing += [f"signal/{k}" for k in meta["signal_names"] if f"signal/{k}" not in data.files]
                if missing:
                    raise ResultFileError(f"{path}: missing {', '.join(missing)}")
                signals = {k: data[f"signal/{k}"] for k in meta["signal_names"]}
                traj = cls(
                    tau=data["tau"],
                    y=data["y"],
                    state_names=meta["state_names"],
                    time_scale=meta["time_scale"],
                    signals=signals,
                    units=meta["units"],
                    descriptions=meta["descriptions"],
                    status=meta["status"],
                    message=meta["message"],
                    meta=meta["meta"],
                    warnings=list(meta.get("warnings", [])),
                )
        except FileNotFoundError:
            raise ResultFileError(f"{path}: missing") from None
        except KeyError as exc:
            raise ResultFileError(f"{path}: metadata without {exc}") from None
        except (OSError, EOFError, ValueError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
            raise ResultFileError(f"{path}: unreadable (truncated or corrupt?): {exc}") from None
        n = len(traj.tau)
        if traj.y.ndim != 2 or traj.y.shape[0] != n or any(len(v) != n for v in traj.signals.values()):
            raise ResultFileError(f"{path}: arrays of inconsistent lengths (corrupt?)")
        return traj


@dataclass
class Mode:
    """One eigen-mode of a linearisation."""

    eigenvalue: complex  # dimensionless
    eigenvalue_si: complex  # 1/s
    frequency: float  # natural frequency |lambda| [rad/s]
    damping: float  # -Re/|lambda|
    time_constant: float  # -1/Re [s] (inf for Re = 0; negative if unstable)
    dominant_states: list[tuple[str, float]]  # (name, relative weight)

    @property
    def stable(self) -> bool:
        return self.eigenvalue.real < 0


@dataclass
class Equilibrium:
    """An equilibrium (trim) state and its linear stability.

    Attributes
    ----------
    y
        State in LAKSA's order and scaling.
    controls
        Dimensionless control vector used.
    state_names, control_names
        Names.
    residual
        Infinity norm of ``dy/dtau`` at ``y``.
    iterations
        Newton iterations.
    eigenvalues
        Eigenvalues of the exact Jacobian (dimensionless, complex).
    modes
        Mode table (see :class:`Mode`).
    outputs
        Model outputs at the equilibrium, SI.
    units
        Units of ``outputs``.
    jacobian
        ``d(dy/dtau)/dy`` at the equilibrium (dimensionless).
    statespace
        ``control.StateSpace`` (dimensionless time) with named states and inputs.
    time_scale
        Seconds per unit of tau.
    state_si
        Optional ``(factor, unit)`` per state turning ``y`` into SI; without it states
        are taken as angles (rad) and, if named ``*_dot``, angular rates.
    warnings
        Physically impossible findings (compressive or slack lines, the vehicle at or
        below the ground, non-finite values; see :mod:`laksa_ocp.physical`); computed
        from ``outputs`` and ``y`` when not given.
    """

    y: np.ndarray
    controls: np.ndarray
    state_names: list[str]
    control_names: list[str]
    residual: float
    iterations: int
    eigenvalues: np.ndarray
    modes: list[Mode]
    outputs: dict[str, Any]
    units: dict[str, str]
    jacobian: np.ndarray
    statespace: Any
    time_scale: float
    history: list[float] = field(default_factory=list)
    state_si: list[tuple[float, str]] | None = None
    warnings: list[str] | None = None

    def __post_init__(self) -> None:
        if self.warnings is None:
            self.warnings = physical_warnings(self.outputs, self.y)

    @property
    def status(self) -> str:
        """``"ok"``, or ``"unphysical"`` when :attr:`warnings` is not empty."""
        return "unphysical" if self.warnings else "ok"

    @property
    def stable(self) -> bool:
        """True if every eigenvalue has a negative real part."""
        return bool(np.all(self.eigenvalues.real < 0))

    def state(self) -> dict[str, float]:
        """States by name (angles in rad, rates in rad/s)."""
        n = len(self.y)
        out = {}
        for k, name in enumerate(self.state_names[:n]):
            if self.state_si is not None:
                scale = self.state_si[k][0]
            else:
                scale = 1.0 / self.time_scale if name.endswith("_dot") else 1.0
            out[name] = float(self.y[k] * scale)
        return out

    def _state_unit(self, k: int, name: str) -> str:
        if self.state_si is not None:
            return self.state_si[k][1]
        return "rad/s" if name.endswith("_dot") else "rad"

    def modes_table(self) -> str:
        """The modes as a plain-text table."""
        return format_modes(self.modes)

    def summary(self) -> str:
        """Equilibrium in physical units and the modes table."""
        lines = ["Equilibrium state:"]
        for k, (name, v) in enumerate(self.state().items()):
            unit = self._state_unit(k, name)
            if unit in ("rad", "rad/s"):
                v, unit = np.degrees(v), unit.replace("rad", "deg")
            lines.append(f"  {name:<14s} {v:14.8f} {unit}")
        lines.append(f"  residual |dy/dtau|_inf = {self.residual:.2e} ({self.iterations} Newton steps)")
        lines.append("Outputs:")
        for k, v in self.outputs.items():
            unit = self.units.get(k, "")
            if np.ndim(v) == 0:
                if unit == "rad":
                    lines.append(f"  {k:<22s} {np.degrees(float(v)):14.6f} deg")
                else:
                    lines.append(f"  {k:<22s} {float(v):14.6f} {unit}")
        verdict = "STABLE" if self.stable else "UNSTABLE"
        lines.append(f"Linear stability: {verdict}")
        lines.append(self.modes_table())
        for w in self.warnings:
            lines.append(f"WARNING: not a physical equilibrium: {w}")
        return "\n".join(lines)


def format_modes(modes: list[Mode]) -> str:
    """Plain-text modes table."""
    head = (
        f"{'#':>3} {'eigenvalue (dimensionless)':>30} {'eigenvalue [1/s]':>28} {'freq [rad/s]':>12} "
        f"{'damping':>8} {'T [s]':>10}  dominant states"
    )
    rows = [head, "-" * len(head)]
    for i, m in enumerate(modes, start=1):
        lam, ls = m.eigenvalue, m.eigenvalue_si
        dom = ", ".join(f"{n} {w:.2f}" for n, w in m.dominant_states)
        rows.append(
            f"{i:>3} {lam.real:>14.7g} {lam.imag:>+14.7g}j {ls.real:>13.6g} {ls.imag:>+13.6g}j "
            f"{m.frequency:>12.5g} {m.damping:>8.4f} {m.time_constant:>10.4g}  {dom}"
        )
    return "\n".join(rows)


def as_plain(obj: Mapping[str, Any]) -> dict[str, Any]:
    """JSON-friendly copy of a mapping of numbers/arrays."""
    return {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in obj.items()}
