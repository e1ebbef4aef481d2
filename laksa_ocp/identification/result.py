"""The result of an identification: estimates, uncertainty, fits, reports and files."""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..parameters import ParameterSet
from .identifiability import Uncertainty
from .options import IdentificationOptions


@dataclass(frozen=True)
class Stage:
    """One IPOPT solve of the growing horizon."""

    duration: float
    samples: int
    intervals: int
    status: str
    iterations: int
    objective: float
    replay_intervals: int
    cpu: dict[str, float]
    hessian: str = "exact"


@dataclass
class SignalFit:
    """Measured and fitted values of one signal (SI) on the sample times."""

    name: str
    unit: str
    time: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    sigma: np.ndarray
    noise: str

    def residuals(self) -> np.ndarray:
        """``measured - predicted`` (``nan`` where missing)."""
        return self.measured - self.predicted

    def normalized_residuals(self) -> np.ndarray:
        """Residuals over the stated noise standard deviation."""
        return self.residuals() / self.sigma

    @property
    def rms_normalized(self) -> float:
        r = self.normalized_residuals()
        r = r[np.isfinite(r)]
        return float(np.sqrt(np.mean(r**2))) if r.size else math.nan


def _plain(x: Any) -> Any:
    """JSON-safe copy: non-finite numbers become ``None``."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else json.dumps(k)


def _toml_string(s: str) -> str:
    return json.dumps(s)  # a JSON string is a valid TOML basic string


def write_parameter_toml(
    parameters: ParameterSet,
    path: str | Path,
    *,
    title: str,
    sources: dict[str, str] | None = None,
    notes: dict[str, str] | None = None,
) -> Path:
    """Write ``parameters`` in the format of :mod:`laksa_ocp.parameters` (tables of
    ``{ value, unit, source, note }``), loadable with
    :func:`laksa_ocp.load_parameters` or as a problem's ``[model] parameters`` file."""
    path = Path(path)
    sources = {**parameters.sources, **(sources or {})}
    notes = notes or {}
    tables: dict[str, list[str]] = {}
    for spec in parameters.specs:
        table, key = spec.name.split(".", 1) if "." in spec.name else ("parameters", spec.name)
        entry = f"value = {float(parameters[spec.name])!r}, unit = {_toml_string(spec.unit)}"
        if spec.name in sources:
            entry += f", source = {_toml_string(sources[spec.name])}"
        if spec.name in notes:
            entry += f", note = {_toml_string(notes[spec.name])}"
        tables.setdefault(table, []).append(f"{_toml_key(key)} = {{ {entry} }}")
    lines = [f"# {title}", "", "[about]", f"title = {_toml_string(title)}"]
    if parameters.source:
        lines.append(f"source = {_toml_string(parameters.source)}")
    for table, entries in tables.items():
        lines += ["", f"[{_toml_key(table)}]", *entries]
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)
    return path


@dataclass
class IdentificationResult:
    """Estimated parameters with their uncertainty, the fits and how the solve went.

    Attributes
    ----------
    names, units
        Free parameters and their SI units.
    estimate, start, lower, upper
        Estimates, start values and bounds (SI).
    uncertainty
        Standard deviations, correlations and identifiability from the Fisher
        information of the data (``None`` when the solve ended non-finite).
    fits
        Measured and fitted values of every signal.
    time, states, state_names
        Sample times [s] and the fitted state at each (dimensionless, model order).
    initial_state, initial_state_guess
        Estimated initial state; the guess it started from and how it was made.
    control_origin
        Where each control came from (data column, fixed value, spline derivative).
    parameters
        The full parameter set with the estimates in place.
    success, message
        Whether the last IPOPT solve converged on the whole record, and its status.
    stages
        The growing-horizon solves.
    chi2, degrees_of_freedom
        Sum of squared normalised residuals and ``n_observed - n_free - n_states``.
    interval_mismatch
        Largest state difference between the fitted trajectory and CVODES flying each
        mesh interval from the fitted mesh state (the transcription check).
    cpu_time
        CPU seconds of the whole identification (this process).
    timings
        CPU seconds of the steps after the solves (predictions, uncertainty, check).
    """

    label: str
    model: str
    names: list[str]
    units: list[str]
    estimate: np.ndarray
    start: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    uncertainty: Uncertainty | None
    fits: list[SignalFit]
    time: np.ndarray
    states: np.ndarray
    state_names: list[str]
    initial_state: np.ndarray
    initial_state_guess: tuple[np.ndarray, str]
    control_origin: dict[str, str]
    parameters: ParameterSet
    base_source: str
    data_source: str
    success: bool
    message: str
    stages: list[Stage]
    chi2: float
    degrees_of_freedom: int
    interval_mismatch: float
    options: IdentificationOptions = field(default_factory=IdentificationOptions)
    cpu_time: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    # -- numbers ---------------------------------------------------------------------
    @property
    def std(self) -> np.ndarray:
        """Standard deviations (SI; ``inf`` where the data do not determine it)."""
        if self.uncertainty is None:
            return np.full(len(self.names), np.inf)
        return self.uncertainty.std

    @property
    def identifiable(self) -> np.ndarray:
        """Per parameter: relative standard deviation within the threshold."""
        if self.uncertainty is None:
            return np.zeros(len(self.names), bool)
        return self.uncertainty.identifiable

    @property
    def correlation(self) -> np.ndarray:
        if self.uncertainty is None:
            return np.full((len(self.names),) * 2, np.nan)
        return self.uncertainty.correlation

    @property
    def residual_scale(self) -> float:
        """``sqrt(chi2 / dof)``: about 1 when the stated noise matches the residuals."""
        return math.sqrt(self.chi2 / self.degrees_of_freedom)

    @property
    def at_bound(self) -> np.ndarray:
        """Per parameter: the estimate sits on a bound (relative 1e-6)."""
        tol = 1e-6 * np.maximum(np.abs(self.upper - self.lower), 1e-300)
        return (np.abs(self.estimate - self.lower) <= tol) | (np.abs(self.upper - self.estimate) <= tol)

    def __getitem__(self, name: str) -> dict[str, Any]:
        """``{"estimate", "std", "identifiable", ...}`` of one parameter."""
        try:
            j = self.names.index(name)
        except ValueError:
            raise KeyError(f"'{name}' is not a free parameter; free: {', '.join(self.names)}") from None
        return {
            "estimate": float(self.estimate[j]),
            "std": float(self.std[j]),
            "unit": self.units[j],
            "start": float(self.start[j]),
            "bounds": [float(self.lower[j]), float(self.upper[j])],
            "identifiable": bool(self.identifiable[j]),
            "at_bound": bool(self.at_bound[j]),
        }

    # -- reports ---------------------------------------------------------------------
    def identifiability_report(self) -> list[str]:
        """Lines naming every combination of parameters the data leave undetermined."""
        u = self.uncertainty
        if u is None:
            return ["no identifiability analysis (the solve did not end with finite values)"]
        lines = []
        for d in u.unidentifiable_directions():
            rel = (
                "not determined at all"
                if math.isinf(d.relative_std)
                else f"+-{100 * d.relative_std:.3g} % (1 sigma)"
            )
            lines.append(f"unidentifiable: {d.combination(self.names)}  {rel}")
        if not lines:
            lines.append(f"every combination determined within {100 * u.threshold:g} % (1 sigma)")
        return lines

    def summary(self) -> str:
        """Plain-text table of the estimates and the identifiability report."""
        of = f" of {self.label}" if self.label else ""
        head = f"Identification{of} (model {self.model}) from {self.data_source}"
        lines = [head, f"  status: {'converged' if self.success else 'FAILED'} ({self.message})"]
        st = self.stages[-1]
        lines.append(
            f"  {st.samples} samples, {st.intervals} collocation intervals, {len(self.stages)} solve(s), "
            f"{sum(s.iterations for s in self.stages)} IPOPT iterations, {self.cpu_time:.1f} s CPU"
        )
        lines.append(
            f"  residuals: chi2/dof = {self.chi2 / self.degrees_of_freedom:.3f} "
            f"(1 when the stated noise is right); re-integration mismatch {self.interval_mismatch:.2e}"
        )
        lines.append(
            f"  {'parameter':<20s} {'estimate':>14s} {'std':>12s} {'rel std':>9s} {'start':>12s}  note"
        )
        for j, n in enumerate(self.names):
            est, sd = self.estimate[j], self.std[j]
            rel = abs(sd / est) if est != 0 else math.inf
            notes = []
            if not self.identifiable[j]:
                notes.append("UNIDENTIFIABLE")
            if self.at_bound[j]:
                notes.append("at bound")
            lines.append(
                f"  {n:<20s} {est:>14.6g} {sd:>12.3g} {100 * rel:>8.3g}% {self.start[j]:>12.6g}  "
                f"{self.units[j]} {', '.join(notes)}"
            )
        lines += ["  " + s for s in self.identifiability_report()]
        for f in self.fits:
            lines.append(
                f"  signal {f.name:<20s} noise {f.noise:<28s} rms(residual/sigma) = {f.rms_normalized:.3f}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly description (SI; ``null`` for infinite standard deviations)."""
        u = self.uncertainty
        params = {}
        for n in self.names:
            params[n] = self[n]
        out: dict[str, Any] = {
            "problem": self.label,
            "model": self.model,
            "data": self.data_source,
            "success": self.success,
            "message": self.message,
            "parameters": params,
            "correlation": {"names": self.names, "matrix": self.correlation},
            "identifiability": {
                "threshold_relative_std": None if u is None else u.threshold,
                "singular_values": [] if u is None else u.singular_values,
                "directions": []
                if u is None
                else [
                    {
                        "singular_value": d.singular_value,
                        "relative_std": d.relative_std,
                        "identifiable": d.identifiable,
                        "weights": dict(zip(self.names, d.weights.tolist(), strict=True)),
                        "combination": d.combination(self.names),
                    }
                    for d in u.directions
                ],
                "report": self.identifiability_report(),
            },
            "initial_state": dict(zip(self.state_names, self.initial_state.tolist(), strict=True)),
            "initial_state_std": {}
            if u is None
            else dict(zip(self.state_names, u.initial_state_std.tolist(), strict=True)),
            "signals": {
                f.name: {"unit": f.unit, "noise": f.noise, "rms_normalized_residual": f.rms_normalized}
                for f in self.fits
            },
            "chi2": self.chi2,
            "degrees_of_freedom": self.degrees_of_freedom,
            "residual_scale": self.residual_scale,
            "interval_mismatch": self.interval_mismatch,
            "controls": self.control_origin,
            "stages": [s.__dict__ for s in self.stages],
            "cpu_time_s": self.cpu_time,
            "cpu_after_solve_s": self.timings,
            "options": self.options.__dict__,
        }
        return _plain(out)

    def save_json(self, path: str | Path) -> Path:
        """Write :meth:`to_dict` as JSON (atomically)."""
        path = Path(path)
        tmp = path.with_name(f".{path.name}.partial")
        tmp.write_text(json.dumps(self.to_dict(), indent=1, allow_nan=False))
        tmp.replace(path)
        return path

    def write_parameters(self, path: str | Path) -> Path:
        """The full parameter set with the estimates, as a parameter TOML file.

        Each identified entry's ``source`` names the data and its ``note`` gives the
        standard deviation (and says when the data do not determine it).
        """
        sources, notes = {}, {}
        for j, n in enumerate(self.names):
            sources[n] = f"identified from {self.data_source}"
            sd = self.std[j]
            text = f"std {sd:.3g} {self.units[j]}" if math.isfinite(sd) else "std infinite"
            if not self.identifiable[j]:
                text += "; NOT identifiable from these data (value kept near its start)"
            notes[n] = f"{text}; start {self.start[j]:.6g}"
        title = f"{self.model} parameters identified from {self.data_source}"
        if self.base_source:
            title += f" (other values from {self.base_source})"
        return write_parameter_toml(self.parameters, path, title=title, sources=sources, notes=notes)

    def plot_residuals(self, path: str | Path):
        """Measured vs fitted signals and normalised residuals, one row per signal (PNG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        n = len(self.fits)
        fig, axes = plt.subplots(n, 2, figsize=(11, 2.3 * n), squeeze=False, sharex=True)
        for row, f in zip(axes, self.fits, strict=True):
            factor, unit = (
                (180 / math.pi, f.unit.replace("rad", "deg")) if f.unit.startswith("rad") else (1.0, f.unit)
            )
            row[0].plot(f.time, f.measured * factor, ".", ms=2, color="0.5", label="measured")
            row[0].plot(f.time, f.predicted * factor, "-", lw=1.2, color="C0", label="fitted")
            row[0].set_ylabel(f"{f.name} [{unit}]")
            r = f.normalized_residuals()
            row[1].plot(f.time, r, ".", ms=2, color="C3")
            row[1].axhline(0, color="k", lw=0.6)
            for s in (-2, 2):
                row[1].axhline(s, color="k", lw=0.4, ls="--")
            row[1].set_ylabel("residual / sigma")
            row[1].set_title(f"rms {f.rms_normalized:.2f}", fontsize=8, loc="right")
        axes[0, 0].legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"Identification residuals{' - ' + self.label if self.label else ''}")
        fig.tight_layout()
        path = Path(path)
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path

    def save(self, folder: str | Path) -> dict[str, Path]:
        """Write ``identification.json``, ``identified.toml`` and ``residuals.png`` to ``folder``."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        return {
            "json": self.save_json(folder / "identification.json"),
            "parameters": self.write_parameters(folder / "identified.toml"),
            "plot": self.plot_residuals(folder / "residuals.png"),
        }
