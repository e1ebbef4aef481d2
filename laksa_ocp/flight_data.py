"""Flight data: time series of named signals in SI, read from and written to CSV.

The CSV format is the one ``laksa-ocp simulate ... --csv FILE`` writes and
``laksa-ocp identify`` reads::

    time [s],euler_angles[0] [rad],euler_angles[1] [rad],tension_B+ [N],bar_angle [rad],...
    0.00,0.0123,0.2137,16.76,0.0011,...
    0.02,0.0125,,16.80,0.0012,...

* the first column is the time in seconds (header ``time [s]``, ``t [s]`` is accepted);
* every other column is one named signal: a model state, control or output, a component
  of a vector output written ``name[i]``; the header cell is ``name [unit]``;
* values are in the unit of the header: the model's SI unit, or ``deg``, ``deg/s``...
  for angles and angular rates (converted to SI when read);
* an empty cell (or ``nan``) is a missing sample.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .exceptions import ParameterError
from .inputs.parameters import UNIT_ALTERNATIVES
from .results import Trajectory

TIME_HEADERS = ("time", "t")
_HEADER = re.compile(r"^\s*(?P<name>.*?\S)\s*\[(?P<unit>[^\[\]]*)\]\s*$")
_COMPONENT = re.compile(r"^(?P<name>.+)\[(?P<index>\d+)\]$")


class FlightDataError(ParameterError):
    """A flight-data file or table is invalid (the message names the file and column)."""


@dataclass
class FlightData:
    """Sampled signals of one flight, in SI.

    Attributes
    ----------
    time
        Sample times [s], strictly increasing, shape ``(n,)``.
    columns
        Signal name (``"tension_B+"``, ``"euler_angles[1]"``) to values, shape ``(n,)``;
        ``nan`` marks a missing sample.
    units
        SI unit of each column.
    source
        Where the data came from (file name or description).
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    source: str = ""

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float).ravel()
        where = self.source or None
        if self.time.size < 2:
            raise FlightDataError("flight data need at least two samples", file=where, key="time")
        if not np.all(np.isfinite(self.time)) or np.any(np.diff(self.time) <= 0):
            raise FlightDataError(
                "the time column must be finite and strictly increasing", file=where, key="time"
            )
        cols = {}
        for k, v in self.columns.items():
            a = np.asarray(v, dtype=float).ravel()
            if a.size != self.time.size:
                raise FlightDataError(f"{a.size} values for {self.time.size} sample times", file=where, key=k)
            cols[k] = a
        self.columns = cols

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def __contains__(self, name: str) -> bool:
        return name in self.columns

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(
                f"no column '{name}' in the flight data; columns: {', '.join(self.columns)}"
            ) from None

    def __len__(self) -> int:
        return self.time.size

    @property
    def duration(self) -> float:
        """Time span [s]."""
        return float(self.time[-1] - self.time[0])

    def window(self, start: float | None = None, end: float | None = None) -> FlightData:
        """The samples with ``start <= t <= end`` (seconds)."""
        lo = -math.inf if start is None else start
        hi = math.inf if end is None else end
        keep = (self.time >= lo - 1e-12) & (self.time <= hi + 1e-12)
        return FlightData(
            self.time[keep], {k: v[keep] for k, v in self.columns.items()}, dict(self.units), self.source
        )

    def select(self, names: Sequence[str]) -> FlightData:
        """Only the columns ``names`` (in that order)."""
        return FlightData(
            self.time, {n: self[n] for n in names}, {n: self.units.get(n, "") for n in names}, self.source
        )

    def with_noise(
        self,
        noise: Mapping[str, float | str],
        seed: int,
        *,
        source: str | None = None,
    ) -> FlightData:
        """A copy with white Gaussian noise added to some columns.

        Parameters
        ----------
        noise
            Column name (or base name of a vector signal, e.g. ``"euler_angles"``) to a
            standard deviation: a number in the column's SI unit, or a string ``"2%"``
            (that fraction of each sample's magnitude) or ``"0.5 deg"``.
        seed
            Seed of the :func:`numpy.random.default_rng` generator.
        """
        rng = np.random.default_rng(seed)
        cols = {k: v.copy() for k, v in self.columns.items()}
        matched = set()
        for name in self.columns:
            spec = noise_for(name, noise)
            if spec is None:
                continue
            matched.add(spec[0])
            sigma = noise_sigma(spec[1], cols[name], self.units.get(name, ""), key=name)
            cols[name] = cols[name] + sigma * rng.standard_normal(cols[name].size)
        unknown = set(noise) - matched
        if unknown:
            raise KeyError(f"noise given for unknown column(s): {', '.join(sorted(unknown))}")
        return FlightData(self.time, cols, dict(self.units), source or f"{self.source} with noise")

    def to_csv(self, path: str | Path) -> Path:
        """Write the CSV format described in this module (``nan`` as an empty cell)."""
        path = Path(path)
        header = ["time [s]"] + [f"{k} [{self.units.get(k, '-')}]" for k in self.columns]
        data = np.column_stack([self.time, *self.columns.values()])
        tmp = path.with_name(f".{path.name}.partial")
        with tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(header)
            for row in data:
                w.writerow(["" if not math.isfinite(x) else repr(float(x)) for x in row])
        tmp.replace(path)
        return path

    @classmethod
    def from_trajectory(
        cls, traj: Trajectory, names: Sequence[str] | None = None, *, source: str | None = None
    ) -> FlightData:
        """The scalar signals of a trajectory, vector signals split into ``name[i]``.

        ``names`` selects signals (``"name"`` or ``"name[i]"``); default all.
        """
        cols: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}
        wanted = list(traj.signals) if names is None else list(names)
        for spec in wanted:
            m = _COMPONENT.match(spec)
            base = m.group("name") if m and m.group("name") in traj.signals else spec
            values = traj[base]
            unit = traj.units.get(base, "-")
            if base != spec:
                cols[spec] = values[:, int(m.group("index"))]
                units[spec] = unit
            elif values.ndim == 1:
                cols[spec], units[spec] = values, unit
            else:
                for j in range(values.shape[1]):
                    cols[f"{spec}[{j}]"], units[f"{spec}[{j}]"] = values[:, j], unit
        label = source or str(traj.meta.get("problem", "simulation"))
        return cls(traj.t, cols, units, label)


def noise_for(name: str, noise: Mapping[str, object]) -> tuple[str, object] | None:
    """The entry of ``noise`` that applies to column ``name``: its own key, else the key
    of its vector signal (``"euler_angles"`` for ``"euler_angles[1]"``)."""
    if name in noise:
        return name, noise[name]
    m = _COMPONENT.match(name)
    if m and m.group("name") in noise:
        return m.group("name"), noise[m.group("name")]
    return None


def noise_sigma(spec: float | str, values: np.ndarray, unit: str, *, key: str) -> np.ndarray:
    """Standard deviation per sample of a noise specification.

    ``spec`` is a number (SI), ``"x%"`` (x percent of each sample's magnitude, with a
    floor of x percent of a tenth of the column's RMS so near-zero samples keep a finite
    weight) or ``"value unit"`` (e.g. ``"0.5 deg"``).
    """
    n = values.size
    if isinstance(spec, bool):
        raise ValueError(f"noise of '{key}': expected a number or a string, got {spec!r}")
    if isinstance(spec, (int, float)):
        sigma = float(spec)
        if not (math.isfinite(sigma) and sigma > 0):
            raise ValueError(f"noise of '{key}' must be > 0, got {spec!r}")
        return np.full(n, sigma)
    text = str(spec).strip()
    if text.endswith("%"):
        try:
            frac = float(text[:-1]) / 100.0
        except ValueError:
            raise ValueError(f"noise of '{key}': cannot read {spec!r} as a percentage") from None
        if not (math.isfinite(frac) and frac > 0):
            raise ValueError(f"noise of '{key}' must be > 0 %, got {spec!r}")
        finite = values[np.isfinite(values)]
        rms = float(np.sqrt(np.mean(finite**2))) if finite.size else 0.0
        floor = 0.1 * rms if rms > 0 else 1.0
        return frac * np.maximum(np.abs(np.nan_to_num(values, nan=rms)), floor)
    parts = text.split()
    try:
        value = float(parts[0])
    except (ValueError, IndexError):
        raise ValueError(f"noise of '{key}': cannot read {spec!r} (use 0.01, '2%' or '0.5 deg')") from None
    given_unit = parts[1] if len(parts) > 1 else unit
    factor = unit_factor(given_unit, unit)
    if factor is None:
        raise ValueError(f"noise of '{key}': unit '{given_unit}' is not allowed for a signal in '{unit}'")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"noise of '{key}' must be > 0, got {spec!r}")
    return np.full(n, value * factor)


def unit_factor(given: str, si_unit: str) -> float | None:
    """Factor from ``given`` to ``si_unit`` (1 when equal), ``None`` when not convertible."""
    if given == si_unit:
        return 1.0
    return UNIT_ALTERNATIVES.get(si_unit, {}).get(given)


def _parse_header(cell: str, file: str, column: int) -> tuple[str, str]:
    m = _HEADER.match(cell)
    if not m:
        raise FlightDataError(
            f"header '{cell}' of column {column + 1} is not 'name [unit]'",
            file=file,
            key=cell or f"#{column}",
        )
    return m.group("name"), m.group("unit").strip()


def read_flight_csv(path: str | Path, units: Mapping[str, str] | None = None) -> FlightData:
    """Read a flight-data CSV (format in the module docstring).

    Parameters
    ----------
    path
        The CSV file.
    units
        SI unit expected for each signal name (e.g. from a model); a column in a
        convertible unit (``deg``) is converted, one in another unit is an error.
        Columns not in ``units`` are kept with their own unit.

    Raises
    ------
    FlightDataError
        For an unreadable file, a malformed header or cell, a non-increasing time column,
        a duplicated column or a unit that does not match.
    """
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise FlightDataError(f"cannot read file: {exc.strerror}", file=file) from None
    except UnicodeDecodeError:
        raise FlightDataError("not a text (CSV) file", file=file) from None
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if len(rows) < 3:
        raise FlightDataError("expected a header row and at least two samples", file=file)
    header = [_parse_header(c, file, j) for j, c in enumerate(rows[0])]
    tname, tunit = header[0]
    if tname.lower() not in TIME_HEADERS or tunit != "s":
        raise FlightDataError(
            f"the first column must be the time, 'time [s]'; got '{rows[0][0]}'", file=file, key=rows[0][0]
        )
    names = [h[0] for h in header[1:]]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise FlightDataError("duplicated column", file=file, key=sorted(dup)[0])
    width = len(header)
    values = np.full((len(rows) - 1, width), np.nan)
    for i, row in enumerate(rows[1:], start=2):
        if len(row) > width:
            raise FlightDataError(f"line {i} has {len(row)} cells for {width} columns", file=file)
        for j, cell in enumerate(row):
            cell = cell.strip()
            if not cell:
                continue
            try:
                values[i - 2, j] = float(cell)
            except ValueError:
                raise FlightDataError(
                    f"line {i}: '{cell}' is not a number", file=file, key=rows[0][j]
                ) from None
    if not np.all(np.isfinite(values[:, 0])):
        raise FlightDataError("every sample needs a time", file=file, key=rows[0][0])
    cols: dict[str, np.ndarray] = {}
    col_units: dict[str, str] = {}
    expected = dict(units or {})
    for j, (name, unit) in enumerate(header[1:], start=1):
        base = _COMPONENT.match(name)
        want = expected.get(name, expected.get(base.group("name")) if base else None)
        factor = 1.0
        if want is not None:
            factor = unit_factor(unit, want)
            if factor is None:
                allowed = sorted({want, *UNIT_ALTERNATIVES.get(want, {})})
                raise FlightDataError(
                    f"unit '{unit}' does not match the signal; allowed: {', '.join(allowed)}",
                    file=file,
                    key=rows[0][j],
                )
        cols[name] = values[:, j] * factor
        col_units[name] = want if want is not None else unit
    return FlightData(values[:, 0], cols, col_units, file)
