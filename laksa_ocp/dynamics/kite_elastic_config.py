"""Configuration of a KiteElastic system: vehicles, tethers and how they are linked.

The structure (:class:`Topology`: kites, tether links, lumped masses) is fixed at build
time; files are read by :mod:`laksa_ocp.inputs.kite_elastic`. Inside the model every
value is a parameter with a flat name (``kite_3.mass``, ``tether_5.natural_length``,
``tether_5.up_x``), so it can be swept or optimised without rebuilding.
:func:`laksa_train` makes LAKSA's train of kites in code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..exceptions import ParameterError
from ..parameters import ParameterSet, ParameterSpec
from .rigid_kite import (
    control_derivative_specs,
    environment_specs,
    flight_limit_specs,
    rigid_kite_specs,
    stability_derivative_specs,
)

_P = ParameterSpec
INF = math.inf

REFERENCE_PARAMETERS: tuple[ParameterSpec, ...] = (
    _P("reference.length", "m", "reference length L0 (length scale; not a tether length)", 0, positive=True),
)

ENVIRONMENT_PARAMETERS: tuple[ParameterSpec, ...] = environment_specs()

#: per-kite keys (``kite_<k>.<key>``)
KITE_KEYS: tuple[ParameterSpec, ...] = (
    *rigid_kite_specs("", "kite mass m (kite 1 sets the mass scale)"),
    *stability_derivative_specs(""),
    *control_derivative_specs("", " (LAKSA applies it to delta_e, see laksa_cy_slot)"),
    _P("Cndelta_r", "-", "dCn/ddelta_r"),
    *flight_limit_specs(""),
)

#: per-tether scalar keys (``tether_<j>.<key>``)
TETHER_KEYS: tuple[ParameterSpec, ...] = (
    _P("natural_length", "m", "natural (unstretched) length L00", 0, positive=True),
    _P("young_modulus", "Pa", "Young modulus E", 0, positive=True),
    _P("diameter", "m", "diameter d_t", 0, positive=True),
    _P("damping_time", "s", "Kelvin-Voigt damping time F_t (T = EA (eps + F_t deps/dt))", 0),
    _P("density", "kg/m^3", "material density rho_t", 0, positive=True),
    _P("drag_coefficient", "-", "drag coefficient C_d of the lumped masses", 0),
)

#: vector keys of a tether entry and the scalar parameters they expand to
TETHER_POINTS = {"down_point": ("down_x", "down_y", "down_z"), "up_point": ("up_x", "up_y", "up_z")}
_POINT_TEXT = {
    "down": "of the lower attachment point relative to G of the lower kite (body axes)",
    "up": "of the upper attachment point relative to G of the upper kite (body axes)",
}
MAX_MASSES = 200


@dataclass(frozen=True)
class TetherLink:
    """Structure of one tether.

    Attributes
    ----------
    down
        Kite carrying the lower end (1-based), 0 for the ground anchor.
    up
        Kite carrying the upper end (1-based).
    masses
        Number of lumped masses (0: a single massless spring-damper).
    """

    down: int
    up: int
    masses: int


@dataclass(frozen=True)
class Topology:
    """The structure fixed at build time: number of kites and the tether graph."""

    n_kites: int
    tethers: tuple[TetherLink, ...]

    @property
    def n_tethers(self) -> int:
        return len(self.tethers)

    @property
    def n_masses(self) -> int:
        return sum(t.masses for t in self.tethers)

    @property
    def n_states(self) -> int:
        return 12 * self.n_kites + 6 * self.n_masses

    def mass_offsets(self) -> list[int]:
        """Flat index of the first mass of each tether."""
        out, k = [], 0
        for t in self.tethers:
            out.append(k)
            k += t.masses
        return out

    def validate(self, *, file: str | None = None) -> None:
        """Check indices and connectivity (every kite linked to the ground)."""
        if self.n_kites < 1:
            raise ParameterError("at least one [[kite]] entry is needed", file=file, key="kite")
        if not self.tethers:
            raise ParameterError("at least one [[tether]] entry is needed", file=file, key="tether")
        for j, t in enumerate(self.tethers, start=1):
            if not 1 <= t.up <= self.n_kites:
                raise ParameterError(
                    f"kite {t.up} does not exist; allowed 1..{self.n_kites} (the upper end is a kite)",
                    file=file,
                    key=f"tether[{j}].up",
                )
            if not 0 <= t.down <= self.n_kites:
                raise ParameterError(
                    f'kite {t.down} does not exist; allowed "ground" (0) or 1..{self.n_kites}',
                    file=file,
                    key=f"tether[{j}].down",
                )
            if t.down == t.up:
                raise ParameterError(
                    f"tether links kite {t.up} to itself", file=file, key=f"tether[{j}].down"
                )
            if not 0 <= t.masses <= MAX_MASSES:
                raise ParameterError(
                    f"number of lumped masses {t.masses} outside [0, {MAX_MASSES}]",
                    file=file,
                    key=f"tether[{j}].masses",
                )
        reached = {0}
        changed = True
        while changed:
            changed = False
            for t in self.tethers:
                if (t.down in reached) != (t.up in reached):
                    reached |= {t.down, t.up}
                    changed = True
        for k in range(1, self.n_kites + 1):
            if k not in reached:
                raise ParameterError(
                    f"kite {k} is not connected to the ground by any chain of tethers",
                    file=file,
                    key=f"kite[{k}]",
                )


def parameter_specs(topology: Topology) -> tuple[ParameterSpec, ...]:
    """The flat parameter schema of a topology."""
    specs = list(REFERENCE_PARAMETERS + ENVIRONMENT_PARAMETERS)
    for k in range(1, topology.n_kites + 1):
        specs += [
            replace(s, name=f"kite_{k}.{s.name}", description=f"kite {k}: {s.description}") for s in KITE_KEYS
        ]
    for j in range(1, topology.n_tethers + 1):
        specs += [
            replace(s, name=f"tether_{j}.{s.name}", description=f"tether {j}: {s.description}")
            for s in TETHER_KEYS
        ]
        for end, names in (("down", TETHER_POINTS["down_point"]), ("up", TETHER_POINTS["up_point"])):
            for axis, n in zip("xyz", names, strict=True):
                specs.append(_P(f"tether_{j}.{n}", "m", f"tether {j}: {axis}_B {_POINT_TEXT[end]}"))
    return tuple(specs)


@dataclass(frozen=True)
class Configuration:
    """A validated configuration: structure plus SI values of every parameter.

    Attributes
    ----------
    topology
        Structure (kites, tether links, masses).
    values
        ``(parameter name, SI value)`` pairs, schema order.
    sources
        ``(parameter name, source text)`` pairs where the file gives one.
    kite_names
        Display name of each kite.
    file
        The file it was read from (``None`` if built in code).
    about
        The ``[about]`` table as ``(key, text)`` pairs.
    """

    topology: Topology
    values: tuple[tuple[str, float], ...]
    sources: tuple[tuple[str, str], ...] = ()
    kite_names: tuple[str, ...] = ()
    file: str | None = None
    about: tuple[tuple[str, str], ...] = ()

    @property
    def specs(self) -> tuple[ParameterSpec, ...]:
        return parameter_specs(self.topology)

    def parameter_set(self) -> ParameterSet:
        """The values as a validated :class:`ParameterSet` (model parameter order)."""
        return ParameterSet(self.specs, dict(self.values), source=self.file, sources=dict(self.sources))


# --- generated configurations ---------------------------------------------------------

#: LAKSA's default kite (Fun_PD_KE), SI
LAKSA_KITE: dict[str, float] = {
    "chord": 1.5,
    "span": 5.8,
    "mass": 4.0,
    "height": 3.0,
    "tip_height": 2.0,
    "area": 14.4,
    "Ix": 21.1,
    "Iy": 4.7,
    "Iz": 17.9,
    "Ixz": 0.0,
    "Cx0": -0.065,
    "Cxalpha": 0.18,
    "Cybeta": -1.6,
    "Cz0": 0.12,
    "Czalpha": -3.0,
    "Clbeta": 0.1,
    "Clp": -0.15,
    "Cm0": 0.13,
    "Cmalpha": -0.76,
    "Cmq": -0.17,
    "Cnbeta": -0.03,
    "Cnr": -0.002,
    "Cydelta_r": 0.0,
    "Cmdelta_e": 0.0,
    "Cldelta_a": 0.0,
    "Cldelta_r": 0.0,
    "Cndelta_r": 0.0,
    "reference_speed": 7.0,
    "stall_angle": math.radians(25.0),
    "max_sideslip": math.radians(15.0),
}
LAKSA_ENVIRONMENT: dict[str, float] = {
    "gravity": 9.81,
    "air_density": 1.225,
    "wind_speed": 7.0,
    "shear_exponent": 0.14,
    "reference_height": 10.0,
    "gust_amplitude": 0.0,
    "gust_frequency": 0.0,
}
LAKSA_TETHER: dict[str, float] = {
    "natural_length": 100.0,
    "young_modulus": 90e9,
    "diameter": 0.002,
    "damping_time": 0.01 * math.sqrt(100.0 / 9.81),
    "density": 970.0,
    "drag_coefficient": 1.0,
}


def laksa_train(
    n_kites: int,
    *,
    masses: int = 3,
    natural_length: float = 100.0,
    reference_length: float = 100.0,
    up_point: Sequence[float] = (0.75, 2.9, 2.0),
) -> Configuration:
    """LAKSA's train: kite ``k`` held by two tethers from ``G`` of kite ``k-1`` (ground for
    ``k = 1``) to the points ``(x, +-y, z)`` of kite ``k``; all kites and tethers alike.

    ``laksa_train(10)`` is LAKSA's default (``models/kite_elastic/train_10.toml``).
    """
    if n_kites < 1:
        raise ValueError("n_kites must be >= 1")
    links = []
    for k in range(1, n_kites + 1):
        links += [TetherLink(k - 1, k, masses), TetherLink(k - 1, k, masses)]
    topo = Topology(n_kites, tuple(links))
    vals: dict[str, float] = {"reference.length": reference_length}
    vals.update({f"environment.{k}": v for k, v in LAKSA_ENVIRONMENT.items()})
    for k in range(1, n_kites + 1):
        vals.update({f"kite_{k}.{key}": v for key, v in LAKSA_KITE.items()})
    x, y, z = (float(c) for c in up_point)
    for j in range(1, 2 * n_kites + 1):
        vals.update({f"tether_{j}.{key}": v for key, v in LAKSA_TETHER.items()})
        vals[f"tether_{j}.natural_length"] = natural_length
        side = 1.0 if j % 2 else -1.0
        vals.update({f"tether_{j}.down_x": 0.0, f"tether_{j}.down_y": 0.0, f"tether_{j}.down_z": 0.0})
        vals.update({f"tether_{j}.up_x": x, f"tether_{j}.up_y": side * y, f"tether_{j}.up_z": z})
    specs = parameter_specs(topo)
    return Configuration(
        topology=topo,
        values=tuple((s.name, vals[s.name]) for s in specs),
        kite_names=tuple(f"kite {k}" for k in range(1, n_kites + 1)),
        about=(("title", f"LAKSA-style train of {n_kites} kites"),),
    )


def initial_guess(topology: Topology, values: Mapping[str, float]) -> np.ndarray:
    """LAKSA's automatic equilibrium guess (dimensionless state, LAKSA order).

    Every kite at pitch 15 deg, at rest; kite ``k`` displaced by ``1.08 L00/L0`` along a
    75 deg elevation line from the kite (or ground) it hangs from; masses equally spaced on
    the straight line between their tether's end points. For a general graph the kites are
    placed in breadth-first order from the ground, through the last tether that links
    them to an already placed node (LAKSA's choice for its train).
    """
    L0 = values["reference.length"]
    theta = math.radians(15.0)
    el = math.radians(75.0)
    direction = np.array([-math.cos(el), 0.0, -math.sin(el)])
    pos: dict[int, np.ndarray] = {0: np.zeros(3)}
    pending = True
    while pending:
        pending = False
        for k in range(1, topology.n_kites + 1):
            if k in pos:
                continue
            best = None
            for j, t in enumerate(topology.tethers, start=1):
                if t.up == k and t.down in pos:
                    best = (j, t.down, 1.0)
                elif t.down == k and t.up in pos:
                    best = (j, t.up, -1.0)
            if best is not None:
                j, parent, sign = best
                ell = values[f"tether_{j}.natural_length"] / L0
                pos[k] = pos[parent] + sign * 1.08 * ell * direction
                pending = True
    # body -> Earth rotation at attitude (0, theta, 0): r_E = R^T g
    c, s = math.cos(theta), math.sin(theta)
    RT = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    y = np.zeros(topology.n_states)
    for k in range(1, topology.n_kites + 1):
        b = 12 * (k - 1)
        y[b + 0], y[b + 2] = pos[k][0], pos[k][2]
        y[b + 7] = theta
    base = 12 * topology.n_kites
    m = 0
    for j, t in enumerate(topology.tethers, start=1):

        def point(kite: int, end: str, j: int = j) -> np.ndarray:
            if kite == 0:
                return np.zeros(3)
            g = np.array([values[f"tether_{j}.{end}_{a}"] for a in "xyz"]) / L0
            return pos[kite] + RT @ g

        rD, rU = point(t.down, "down"), point(t.up, "up")
        for ell in range(1, t.masses + 1):
            y[base + 3 * m : base + 3 * m + 3] = rD + ell * (rU - rD) / (t.masses + 1)
            m += 1
    return y
