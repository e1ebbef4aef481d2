"""Equilibrium branches as results: table (CSV/JSON, SI units in the headers), physical
checks, plots with stable and unstable parts and the bifurcations marked.

Table columns, in order: ``point`` (``regular``, ``fold``, ``hopf``, ``branch_point``,
``corner``),
the continuation parameter with its unit (``environment.wind_speed [m/s]``), the
abscissa when one is defined, every state in SI (``gamma [rad]``), the outputs (vector
components as ``position_G[2] [m]``), the leading eigenvalues in SI (``eig1_re [1/s]``,
``eig1_im [rad/s]``, ... by decreasing real part), ``stable`` (every eigenvalue in the
left half-plane), ``physical`` and ``issues``.

Each point is checked by :func:`laksa_ocp.physical.physical_warnings`: ``issues`` lists
its findings, and a point is *physical* unless a line is compressed (a negative
tension), the vehicle or a tether mass is at or below the ground, or a value is not
finite (a slack line is listed but possible). Impossible points stay on the branch (they
are equilibria of the equations) but are flagged and drawn apart.
"""

from __future__ import annotations

import csv
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .physical import physical_warnings

#: plot marker of each bifurcation kind
MARKERS = (("fold", "o"), ("hopf", "s"), ("branch_point", "^"), ("corner", "D"))

_COMPONENT = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")


def physical_issues(outputs: Mapping[str, Any], y: np.ndarray) -> tuple[str, bool]:
    """The findings of :func:`laksa_ocp.physical.physical_warnings` at one equilibrium
    (``"; "``-joined, ``""`` when none), and whether it is physically possible: a slack
    line is listed but possible; a compressed line, the ground or non-finite values are
    not."""
    impossible = physical_warnings(outputs, y, slack=False)
    return "; ".join(physical_warnings(outputs, y, slack=True)), not impossible


@dataclass
class Bifurcation:
    """A fold, Hopf or branch point found on a branch.

    Attributes
    ----------
    kind
        ``"fold"``, ``"hopf"``, ``"branch_point"`` or ``"corner"`` (the parameter turns
        back across a switch of the model, without a zero eigenvalue).
    value
        Parameter value (SI).
    y
        State (dimensionless, model order).
    eigenvalue
        The critical eigenvalue (dimensionless): the Hopf pair's upper member, or the
        real eigenvalue nearest zero.
    time_scale
        Seconds per unit of tau at the point.
    eigenvector
        Its eigenvector (largest component 1).
    eigenvalues
        All eigenvalues at the point, sorted by decreasing real part (dimensionless).
    refined
        Whether the point was located to the refinement tolerance (otherwise it is
        interpolated between the two branch points around it).
    arclength
        Scaled arclength from the preceding branch point.
    index
        Row of the point in the branch table.
    """

    kind: str
    value: float
    y: np.ndarray
    eigenvalue: complex
    time_scale: float
    eigenvector: np.ndarray
    eigenvalues: np.ndarray
    refined: bool
    arclength: float = 0.0
    index: int = -1

    @property
    def eigenvalue_si(self) -> complex:
        """The critical eigenvalue, 1/s."""
        return self.eigenvalue / self.time_scale

    @property
    def frequency(self) -> float:
        """Angular frequency of a Hopf point, rad/s (0 otherwise)."""
        return abs(self.eigenvalue.imag) / self.time_scale if self.kind == "hopf" else 0.0

    @property
    def period(self) -> float:
        """Period of the oscillation born at a Hopf point, s (``inf`` otherwise)."""
        return 2 * math.pi / self.frequency if self.frequency > 0 else math.inf

    def describe(self, parameter: str, unit: str) -> str:
        """One line: kind, location, critical eigenvalue."""
        where = f"{parameter} = {self.value:.10g} {unit}"
        tag = "" if self.refined else " (not refined)"
        if self.kind == "hopf":
            return (
                f"Hopf at {where}: frequency {self.frequency:.6g} rad/s (period {self.period:.5g} s), "
                f"eigenvalue {self.eigenvalue_si.real:+.2e}{self.eigenvalue_si.imag:+.6g}j 1/s{tag}"
            )
        if self.kind == "corner":
            return f"corner (non-smooth turning point) at {where}{tag}"
        name = "fold" if self.kind == "fold" else "branch point"
        return f"{name} at {where}: eigenvalue {self.eigenvalue_si.real:+.2e} 1/s{tag}"

    def as_dict(self) -> dict[str, Any]:
        """JSON form: the fields ``kind``, ``value``, ``index``, ``refined`` as they are,
        the critical eigenvalue, frequency and period in SI, the state as a list."""
        return {
            **{name: getattr(self, name) for name in ("kind", "value", "index", "refined")},
            "eigenvalue_re": self.eigenvalue_si.real,
            "eigenvalue_im": self.eigenvalue_si.imag,
            "frequency_rad_s": self.frequency,
            "period_s": self.period if math.isfinite(self.period) else None,
            "y": self.y.tolist(),
        }


@dataclass(frozen=True)
class Abscissa:
    """A plotting axis other than the parameter: a linear combination of scalar outputs,
    e.g. the line-length difference ``{"line_length_A+": 1, "line_length_A-": -1}``."""

    name: str
    unit: str
    terms: Mapping[str, float]

    def values(self, branch: Branch) -> np.ndarray:
        return sum(c * np.asarray(branch.outputs[k], float) for k, c in self.terms.items())


@dataclass(frozen=True)
class BranchPanel:
    """One branch plot: signals (states, outputs ``name[k]``, ``max_real_eigenvalue``)
    against the parameter (or the abscissa); ``("eigenvalues",)`` alone draws the real
    parts of the six leading eigenvalues."""

    name: str
    signals: tuple[str, ...]
    title: str = ""


@dataclass
class Branch:
    """A branch of equilibria (see :func:`laksa_ocp.continuation.continue_equilibria`).

    Attributes
    ----------
    parameter, unit
        Name and SI unit of the continuation parameter.
    values
        Parameter at every point, shape ``(n,)``.
    y
        States, dimensionless, ``(n, nx)``.
    state_names, state_units
        Per state.
    state_factors
        SI factor of every state at every point, ``(n, nx)``.
    eigenvalues
        All eigenvalues (dimensionless), ``(n, nx)``, by decreasing real part.
    time_scale
        Seconds per unit of tau at every point.
    kinds
        ``"regular"`` or the bifurcation kind of each point.
    outputs, output_units
        Model outputs (SI) at every point.
    issues
        Physical findings at each point (``""``: none).
    possible
        Whether each point is physically possible (see the module docstring).
    bifurcations
        The bifurcations, in branch order.
    status, message
        How the branch ended: ``"completed"``, ``"turned_back"`` (left the range at its
        start side after a fold), ``"step_too_small"``, ``"max_points"``.
    stats
        Points, rejected steps, corrector iterations, CPU time.
    abscissa
        Optional plotting axis.
    """

    parameter: str
    unit: str
    values: np.ndarray
    y: np.ndarray
    state_names: list[str]
    state_units: list[str]
    state_factors: np.ndarray
    eigenvalues: np.ndarray
    time_scale: np.ndarray
    kinds: list[str]
    outputs: dict[str, np.ndarray]
    output_units: dict[str, str]
    issues: list[str]
    possible: list[bool]
    bifurcations: list[Bifurcation]
    status: str
    message: str
    stats: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    abscissa: Abscissa | None = None

    def __len__(self) -> int:
        return len(self.values)

    @property
    def stable(self) -> np.ndarray:
        """Linear stability of every point (every eigenvalue with a negative real part)."""
        return np.all(self.eigenvalues.real < 0, axis=1)

    @property
    def physical(self) -> np.ndarray:
        """Whether every point is physically possible (see the module docstring)."""
        return np.array(self.possible, bool)

    @property
    def states(self) -> np.ndarray:
        """States in SI, ``(n, nx)``."""
        return self.y * self.state_factors

    @property
    def eigenvalues_si(self) -> np.ndarray:
        """Eigenvalues in 1/s, ``(n, nx)``."""
        return self.eigenvalues / self.time_scale[:, None]

    def series(self, spec: str) -> tuple[np.ndarray, str]:
        """Values along the branch of a state, an output (``"name[k]"`` for a
        component) or ``"max_real_eigenvalue"``, with their unit."""
        if spec == "max_real_eigenvalue":
            return self.eigenvalues_si.real[:, 0], "1/s"
        if spec in self.state_names:
            k = self.state_names.index(spec)
            return self.states[:, k], self.state_units[k]
        m = _COMPONENT.match(spec)
        name = m.group("name") if m else spec
        if name not in self.outputs:
            raise KeyError(
                f"no state or output '{name}' on this branch; states: {', '.join(self.state_names)}; "
                f"outputs: {', '.join(self.outputs)}"
            )
        v = np.asarray(self.outputs[name], float)
        if m:
            v = v[:, int(m.group("index"))]
        elif v.ndim > 1:
            raise KeyError(f"output '{name}' is a vector; give a component, e.g. '{name}[0]'")
        return v, self.output_units.get(name, "")

    # -- table -----------------------------------------------------------------------
    def columns(self, n_eigenvalues: int = 4, outputs: Sequence[str] | None = None) -> dict[str, list]:
        """The table as ``{header: values}`` (see the module docstring).

        Parameters
        ----------
        n_eigenvalues
            Leading eigenvalues tabulated.
        outputs
            Output names to include (default all).
        """
        cols: dict[str, list] = {"point": list(self.kinds)}
        cols[f"{self.parameter} [{self.unit}]"] = self.values.tolist()
        if self.abscissa is not None:
            cols[f"{self.abscissa.name} [{self.abscissa.unit}]"] = self.abscissa.values(self).tolist()
        X = self.states
        for k, (name, unit) in enumerate(zip(self.state_names, self.state_units, strict=True)):
            cols[f"{name} [{unit}]"] = X[:, k].tolist()
        for name in self.outputs if outputs is None else outputs:
            v = np.asarray(self.outputs[name], float)
            unit = self.output_units.get(name, "")
            if v.ndim == 1:
                cols[f"{name} [{unit}]"] = v.tolist()
            else:
                for j in range(v.shape[1]):
                    cols[f"{name}[{j}] [{unit}]"] = v[:, j].tolist()
        E = self.eigenvalues_si
        for j in range(min(n_eigenvalues, E.shape[1])):
            cols[f"eig{j + 1}_re [1/s]"] = E[:, j].real.tolist()
            cols[f"eig{j + 1}_im [rad/s]"] = E[:, j].imag.tolist()
        cols["stable"] = self.stable.tolist()
        cols["physical"] = self.physical.tolist()
        cols["issues"] = list(self.issues)
        return cols

    def to_csv(self, path: str | Path, n_eigenvalues: int = 4, outputs: Sequence[str] | None = None) -> Path:
        """Write the table as CSV (one row per point, SI units in the headers)."""
        path = Path(path)
        cols = self.columns(n_eigenvalues, outputs)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in zip(*cols.values(), strict=True):
                w.writerow([repr(v) if isinstance(v, float) else v for v in row])
        return path

    def as_dict(self) -> dict[str, Any]:
        """Everything as plain JSON types: the table columns, all eigenvalues, the
        bifurcations, status and statistics."""
        E = self.eigenvalues_si
        return {
            "parameter": {"name": self.parameter, "unit": self.unit},
            "status": self.status,
            "message": self.message,
            "columns": self.columns(n_eigenvalues=0),
            "eigenvalues": {"unit": "1/s", "re": E.real.tolist(), "im": E.imag.tolist()},
            "bifurcations": [b.as_dict() for b in self.bifurcations],
            "state_dimensionless": self.y.tolist(),
            "stats": self.stats,
            "meta": {
                k: v for k, v in self.meta.items() if isinstance(v, (str, int, float, bool, type(None)))
            },
        }

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`as_dict` as JSON (a non-finite number is written ``null``)."""
        path = Path(path)
        path.write_text(json.dumps(_finite(self.as_dict()), indent=1, allow_nan=False, default=_plain))
        return path

    def summary(self) -> str:
        """A few lines: range, points, stability, bifurcations, flags."""
        st, ph = self.stable, self.physical
        lines = [
            f"Branch in {self.parameter} [{self.unit}] from {self.values[0]:.6g} to {self.values[-1]:.6g}: "
            f"{len(self)} points, {int(np.sum(st))} stable, {int(np.sum(~ph))} physically impossible",
            f"  {self.status}: {self.message}",
        ]
        for b in self.bifurcations:
            lines.append("  " + b.describe(self.parameter, self.unit))
        if not self.bifurcations:
            lines.append("  no fold, Hopf or branch point detected")
        bad = [i for i, ok in enumerate(self.possible) if not ok]
        if bad:
            lo, hi = float(np.min(self.values[bad])), float(np.max(self.values[bad]))
            lines.append(
                f"  physically impossible at {len(bad)} points ({self.parameter} {lo:.6g} to {hi:.6g}), "
                f"e.g. {self.issues[bad[0]]}"
            )
        if "cpu_s" in self.stats:
            st = self.stats
            lines.append(
                f"  {st['rejected_steps']} rejected steps, {st['corrector_iterations']} corrector "
                f"iterations, {st['cpu_s']:.3f} s CPU"
            )
        return "\n".join(lines)

    # -- plots -----------------------------------------------------------------------
    def plot(self, panel: BranchPanel, ax=None):
        """Draw ``panel`` on ``ax`` (a new figure when ``None``); returns the axes.

        Solid: stable; dashed: unstable; grey dotted: physically impossible. Markers:
        fold (circle), Hopf (square), branch point (triangle), corner (diamond).
        """
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(6.4, 3.8))
        x, xunit = self._axis()
        label_x = self.abscissa.name if self.abscissa else self.parameter
        style = np.where(~self.physical, 2, np.where(self.stable, 0, 1))
        looks = [("-", None, "stable"), ("--", None, "unstable"), (":", "0.6", "physically impossible")]
        units = set()
        if panel.signals == ("eigenvalues",):
            return self._plot_spectrum(ax, x, xunit, label_x, panel)
        for k, spec in enumerate(panel.signals):
            y, unit = self.series(spec)
            y, unit = _display(y, unit)
            units.add(unit)
            colour = f"C{k}"
            used = set()
            for i0, i1, s in _runs(style):
                ls, c, what = looks[s]
                lab = f"{spec} ({what})" if s not in used else None
                used.add(s)
                ax.plot(x[i0 : i1 + 1], y[i0 : i1 + 1], ls, color=c or colour, label=lab)
            for kind, marker in MARKERS:
                idx = [b.index for b in self.bifurcations if b.kind == kind and b.index >= 0]
                if idx:
                    lab = kind.replace("_", " ") if k == 0 else None
                    ax.plot(x[idx], y[idx], marker, color="k", mfc="none", ms=8, label=lab)
        ax.set_xlabel(f"{label_x} [{xunit}]")
        ax.set_ylabel(" / ".join(sorted(u for u in units if u)) or "-")
        ax.set_title(panel.title or panel.name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small")
        return ax

    def _plot_spectrum(self, ax, x, xunit, label_x, panel, count: int = 6):
        """Real parts of the ``count`` leading eigenvalues, bifurcations marked on the
        critical one."""
        E = self.eigenvalues_si.real
        for j in range(min(count, E.shape[1])):
            ax.plot(x, E[:, j], "-", lw=1.2, label=f"Re eig{j + 1}")
        ax.axhline(0.0, color="k", lw=0.8)
        for kind, marker in MARKERS:
            pts = [
                (x[b.index], b.eigenvalue_si.real)
                for b in self.bifurcations
                if b.kind == kind and b.index >= 0
            ]
            if pts:
                xs, ys = zip(*pts, strict=True)
                ax.plot(xs, ys, marker, color="k", mfc="none", ms=8, label=kind.replace("_", " "))
        ax.set_xlabel(f"{label_x} [{xunit}]")
        ax.set_ylabel("1/s")
        ax.set_title(panel.title or panel.name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2)
        return ax

    def _axis(self) -> tuple[np.ndarray, str]:
        if self.abscissa is not None:
            return _display(self.abscissa.values(self), self.abscissa.unit)
        return _display(self.values, self.unit)

    def save_plots(self, panels: Sequence[BranchPanel], folder: str | Path) -> list[Path]:
        """Write each panel to ``<folder>/<panel.name>.png``."""
        from .plotting import save_panel_figures

        return save_panel_figures(panels, folder, self.plot, height=3.8)

    def default_panels(self) -> list[BranchPanel]:
        """Altitude, angle of attack (when the model has them) and the real parts of
        the leading eigenvalues."""
        panels = []
        for name, title in (("altitude", "Altitude"), ("alpha", "Angle of attack")):
            if name in self.outputs and np.ndim(self.outputs[name]) == 1:
                panels.append(BranchPanel(name, (name,), title))
        panels.append(BranchPanel("eigenvalues", ("eigenvalues",), "Real parts of the leading eigenvalues"))
        return panels


def _display(v: np.ndarray, unit: str) -> tuple[np.ndarray, str]:
    """Angles in degrees for plots."""
    if unit == "rad":
        return np.degrees(v), "deg"
    if unit == "rad/s":
        return np.degrees(v), "deg/s"
    return np.asarray(v, float), unit


def _runs(style: np.ndarray) -> list[tuple[int, int, int]]:
    """Maximal runs ``(first, last, style)`` of equal style, each extended to the next
    run's first point so the curve stays connected."""
    out = []
    i0 = 0
    for i in range(1, len(style) + 1):
        if i == len(style) or style[i] != style[i0]:
            out.append((i0, min(i, len(style) - 1), int(style[i0])))
            i0 = i
    return out


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by ``None`` (valid JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def _plain(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
