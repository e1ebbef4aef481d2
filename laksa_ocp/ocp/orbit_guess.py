"""Cold starts from a prescribed crosswind path (loops and figure-eights).

A loop cannot come from simulating an equilibrium plus a law when no law flies it; it is
prescribed instead: the kite moves at constant ground speed on a circle of the tether
sphere (the cone about an axis at a given elevation, pointing downwind), or along a
figure-eight (a Lissajous curve in azimuth and elevation about a centre of the wind
window), oriented as a wing on that path. The model converts the path into its states (a
registered pose converter, :data:`laksa_ocp.registry.POSE_CONVERTERS`); the homotopy of
:mod:`laksa_ocp.ocp.solve` then turns this kinematic guess into a solution of the
dynamics near it.

Earth axes are the models' (LAKSA's): ``x`` upwind (the wind blows along ``-x``), ``z``
down, the anchor at the origin.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..model import Model

#: ``(model, p, positions, period, angle_of_attack, *, rotor_speed) -> (Y, windings)``
#: (``rotor_speed`` dimensionless, passed only when the orbit sets one)
PoseConverter = Callable[..., tuple[np.ndarray, dict[str, int]]]
#: pose converters by model name (the built-in ones are registered in :mod:`laksa_ocp.registry`)
POSE_CONVERTERS: dict[str, PoseConverter] = {}


@dataclass(frozen=True, kw_only=True)
class PathMotion:
    """How a prescribed path is flown, beyond its shape (keyword-only fields of
    :class:`CircularOrbit` and :class:`FigureEightOrbit`, described there)."""

    rotation: int = 1
    start_angle: float = 0.0
    axis_azimuth: float = 0.0
    angle_of_attack: float = 0.0
    rotor_speed: float = 0.0

    def _check_motion(self, ground_speed: float, radius: float) -> None:
        if ground_speed <= 0 or radius <= 0:
            raise ValueError("ground_speed and radius must be positive")
        if self.rotation not in (1, -1):
            raise ValueError("rotation must be +1 or -1")
        if not math.isfinite(self.rotor_speed):
            raise ValueError("rotor_speed must be finite")


@dataclass(frozen=True)
class CircularOrbit(PathMotion):
    """A circle on the tether sphere flown at constant ground speed (SI, radians).

    Attributes
    ----------
    axis_elevation
        Elevation of the cone axis above the horizon (downwind).
    cone_angle
        Half-angle of the cone (the circle's angular radius seen from the anchor).
    ground_speed
        Speed of the kite along the circle (m/s).
    radius
        Sphere radius: the tether length (m).
    rotation
        ``+1``: positive (right-handed) rotation about the axis from the anchor to the
        circle's centre; ``-1`` the other way.
    start_angle
        Angle on the circle at t = 0, from the crosswind direction ``+y`` (rad).
    axis_azimuth
        Azimuth of the axis from downwind, positive towards ``+y`` (rad).
    angle_of_attack
        Pitch of the nose above the air-relative velocity (rad).
    rotor_speed
        Spin rate of every on-board rotor relative to the kite (rad/s), held constant
        along the loop; 0 (default) leaves the converter's default (rotors at rest).
    """

    axis_elevation: float
    cone_angle: float
    ground_speed: float
    radius: float

    def __post_init__(self) -> None:
        if not 0 < self.cone_angle < math.pi / 2:
            raise ValueError("cone_angle must lie in (0, 90) deg")
        self._check_motion(self.ground_speed, self.radius)
        lowest = self.axis_elevation - self.cone_angle
        if lowest <= 0 or self.axis_elevation + self.cone_angle >= math.pi:
            raise ValueError("the circle must stay above the ground: need 0 < elevation - cone")

    @property
    def period(self) -> float:
        """Time of one loop (s)."""
        return 2 * math.pi * self.radius * math.sin(self.cone_angle) / self.ground_speed

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Kite positions (m, Earth axes) at ``times`` (s), shape ``(len(times), 3)``."""
        el, az = self.axis_elevation, self.axis_azimuth
        downwind = np.array([-math.cos(az), math.sin(az), 0.0])
        up = np.array([0.0, 0.0, -1.0])
        axis = math.cos(el) * downwind + math.sin(el) * up
        e1 = np.cross(up, downwind)  # horizontal crosswind, perpendicular to the axis
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        s = self.start_angle + self.rotation * 2 * math.pi * np.asarray(times, float) / self.period
        c = self.cone_angle
        ring = np.cos(s)[:, None] * e1 + np.sin(s)[:, None] * e2
        return self.radius * (math.cos(c) * axis + math.sin(c) * ring)


@dataclass(frozen=True)
class FigureEightOrbit(PathMotion):
    """A figure-eight on the tether sphere (SI, radians): a Lissajous curve in the wind
    window, azimuth ``axis_azimuth + half_width sin s`` and elevation
    ``axis_elevation + half_height sin 2s``, with ``s`` advancing uniformly in time.

    With ``rotation = +1`` the kite crosses the centre twice per period, climbing both
    times (towards ``+y`` at ``s = 0``), and dives at the sides; ``-1`` runs the same
    curve backwards: diving through the centre (towards ``-y`` at ``s = 0``), climbing at
    the sides, as pumping kites usually fly their figure-eights. The heading
    turns once one way in one lobe and once the other way in the other, so no attitude
    angle winds over the period. ``period`` is the path length
    over ``ground_speed`` (the speed varies along the curve; its mean is
    ``ground_speed``). Other attributes as :class:`CircularOrbit`.
    """

    axis_elevation: float
    half_width: float
    half_height: float
    ground_speed: float
    radius: float

    def __post_init__(self) -> None:
        if not 0 < self.half_width < math.pi / 2 or not 0 < self.half_height < math.pi / 2:
            raise ValueError("half_width and half_height must lie in (0, 90) deg")
        self._check_motion(self.ground_speed, self.radius)
        if (
            self.axis_elevation - self.half_height <= 0
            or self.axis_elevation + self.half_height >= math.pi / 2
        ):
            raise ValueError("the figure-eight must stay above the ground and below the zenith")

    def _directions(self, s: np.ndarray) -> np.ndarray:
        az = self.axis_azimuth + self.half_width * np.sin(s)
        el = self.axis_elevation + self.half_height * np.sin(2 * s)
        return np.column_stack([-np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])

    @property
    def period(self) -> float:
        """Time of one figure-eight (s): its length over the mean ground speed."""
        d = self._directions(np.linspace(0.0, 2 * math.pi, 2049))
        length = self.radius * float(np.sum(np.linalg.norm(np.diff(d, axis=0), axis=1)))
        return length / self.ground_speed

    def positions(self, times: np.ndarray) -> np.ndarray:
        """Kite positions (m, Earth axes) at ``times`` (s), shape ``(len(times), 3)``."""
        s = self.start_angle + self.rotation * 2 * math.pi * np.asarray(times, float) / self.period
        return self.radius * self._directions(s)


#: the prescribed paths a cold start can follow
Orbit = CircularOrbit | FigureEightOrbit


def orbit_states(
    model: Model, p: np.ndarray, orbit: Orbit, samples: int = 256
) -> tuple[np.ndarray, float, dict[str, int]]:
    """Model states on ``orbit`` at ``samples`` equally spaced times over one loop.

    Returns
    -------
    Y
        Dimensionless states, shape ``(samples, n_states)``, at ``k T / samples``.
    period
        Dimensionless period ``T``.
    windings
        Whole turns of the angles that wind over the loop.
    """
    if model.name not in POSE_CONVERTERS:
        raise ValueError(
            f"no pose converter for model '{model.name}' (circular-orbit guesses exist for: "
            f"{', '.join(sorted(POSE_CONVERTERS)) or 'none'})"
        )
    length, time_scale, _ = model.reference_scales(p)
    T = orbit.period / time_scale
    times = np.arange(samples) * orbit.period / samples
    r = orbit.positions(times) / length
    convert = POSE_CONVERTERS[model.name]
    if orbit.rotor_speed:
        spin = orbit.rotor_speed * time_scale
        Y, windings = convert(model, p, r, T, orbit.angle_of_attack, rotor_speed=spin)
    else:
        Y, windings = convert(model, p, r, T, orbit.angle_of_attack)
    return Y, T, windings


def periodic_sampler(Y: np.ndarray, period: float, offsets: np.ndarray) -> Callable[[float], np.ndarray]:
    """Linear interpolation of a periodic series with per-period ``offsets`` (windings)."""
    M = Y.shape[0]
    t = np.arange(M + 1) * period / M
    ext = np.vstack([Y, Y[0] + offsets])

    def sample(s: float) -> np.ndarray:
        turns, frac = divmod(float(s), period)
        y = np.array([np.interp(frac, t, ext[:, j]) for j in range(Y.shape[1])])
        return y + turns * offsets

    return sample
