"""Crosswind figures of merit: Loyd's limit for a kite and the wind-window elevation of
a cycle.

Loyd's crosswind limit (Loyd 1980) is the power a kite of lift and drag coefficients
``C_L, C_D`` harvests flying crosswind at the optimal reel-out speed (a third of the
wind speed), tether and gravity neglected::

    P_Loyd = (2/27) rho A C_L (C_L/C_D)^2 v_w^3 cos^3(elevation)

Written with the forces ``L_0 = q A C_L`` and ``D_0 = q A C_D`` that the wind
``v_w`` (dynamic pressure ``q``) exerts on the kite held at rest, it is
``(4/27) v_w L_0^3 / D_0^2``: the figure here is computed that way from the model's own
aerodynamic force, so it uses whatever aerodynamics, air density and wind profile the
model has, at the point of the sky it is evaluated at. The kite's best ``C_L^3/C_D^2``
is found by a scan of the angle of attack within the range the problem allows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..model import Model
from ..results import Trajectory
from .orbit_guess import POSE_CONVERTERS


@dataclass(frozen=True)
class LoydLimit:
    """Loyd's limit of a kite at one point of the wind window (SI).

    Attributes
    ----------
    power
        ``(4/27) v_w L_0^3/D_0^2 cos^3(elevation)`` (W), at the best angle of attack.
    lift, drag
        ``L_0`` and ``D_0`` (N) at that angle of attack: ``C_L^3/C_D^2`` is
        ``L_0^3/D_0^2`` over ``q A``.
    lift_to_drag
        ``C_L/C_D`` at that angle of attack.
    angle_of_attack
        The model's angle of attack there (rad).
    wind_speed
        Wind at the evaluation point (m/s).
    elevation
        Elevation whose ``cos^3`` the power carries (rad).
    """

    power: float
    lift: float
    drag: float
    lift_to_drag: float
    angle_of_attack: float
    wind_speed: float
    elevation: float


def _rest_states(model: Model, p: np.ndarray, position: np.ndarray, pitch: float) -> np.ndarray:
    """The model's state with the kite at rest at ``position`` (dimensionless), nose
    upwind and pitched ``pitch`` above the wind."""
    convert = POSE_CONVERTERS[model.name]
    Y, _ = convert(model, p, np.tile(position, (4, 1)), 1.0, pitch)
    return Y[0]


def loyd_limit(
    model: Model,
    p: np.ndarray,
    *,
    elevation: float,
    altitude: float | None = None,
    alpha_range: tuple[float, float] = (math.radians(-5.0), math.radians(25.0)),
    samples: int = 301,
) -> LoydLimit:
    """Loyd's limit of ``model``'s kite with the ``cos^3`` of ``elevation`` (rad).

    The kite is held at rest, tether straight, at ``elevation`` straight downwind, at
    ``altitude`` (m; default: the reference tether length times ``sin(elevation)``),
    and pitched through ``samples`` angles; the angles whose angle of attack (the
    model's output ``alpha``) lies in ``alpha_range`` are kept and the one with the
    largest ``L_0^3/D_0^2`` is reported. Only the kite's own aerodynamic force counts
    (no tether drag), so the limit is an upper bound of what the system could reach.
    """
    if model.name not in POSE_CONVERTERS:
        raise ValueError(f"no pose converter for model '{model.name}': cannot place its kite")
    length = model.reference_scales(p)[0]
    height = length * math.sin(elevation) if altitude is None else altitude
    radius = height / math.sin(elevation) / length
    position = radius * np.array([-math.cos(elevation), 0.0, -math.sin(elevation)])
    u = model.control_vector(None, p)
    best = None
    for pitch in np.linspace(alpha_range[0] - 0.1, alpha_range[1] + 0.1, samples):
        y = _rest_states(model, p, position, float(pitch))
        out = model.evaluate_outputs(0.0, y, u, p)
        alpha = float(np.ravel(out["alpha"])[0])
        if not alpha_range[0] <= alpha <= alpha_range[1]:
            continue
        force = np.ravel(out["aero_force"])
        air = np.ravel(out["wind_kite"]) - np.ravel(out["velocity_kite"])
        v_w = float(np.linalg.norm(air))
        drag = float(force @ air) / v_w
        lift = float(np.linalg.norm(force - drag * air / v_w))
        if drag <= 0:
            continue
        factor = lift**3 / drag**2
        if best is None or factor > best[0]:
            best = (factor, lift, drag, alpha, v_w)
    if best is None:
        raise ValueError("no pitch of the scan gives an angle of attack within alpha_range")
    factor, lift, drag, alpha, v_w = best
    return LoydLimit(
        power=4.0 / 27.0 * v_w * factor * math.cos(elevation) ** 3,
        lift=lift,
        drag=drag,
        lift_to_drag=lift / drag,
        angle_of_attack=alpha,
        wind_speed=v_w,
        elevation=elevation,
    )


def mean_elevation(traj: Trajectory, position: str = "position_kite") -> float:
    """Time-mean elevation (rad) of ``position`` above the horizon over ``traj``."""
    r = np.asarray(traj[position], float)
    el = np.arctan2(-r[:, 2], np.hypot(r[:, 0], r[:, 1]))
    t = np.asarray(traj.t, float)
    return float(np.trapezoid(el, t) / (t[-1] - t[0]))


def path_crossings(
    azimuth: np.ndarray, elevation: np.ndarray, samples: int = 400
) -> list[tuple[float, float]]:
    """Points where a closed flight path crosses itself in the wind window.

    ``azimuth`` and ``elevation`` (any one angle unit) sample one period, the last sample
    closing on the first; the path is resampled to at most ``samples`` points and every
    pair of segments is intersected, each segment taken half-open (its start in, its
    end out), so a crossing at a sample point counts once. A loop (a circle) has no
    crossing, a figure-eight one. Parallel segments never cross (a path retraced
    exactly, which a sweep flown back and forth along one arc comes close to, is not
    counted as crossing). Returns ``(azimuth, elevation)`` of each crossing, in the
    path's units, to the resampled path's resolution.
    """
    P = np.c_[np.asarray(azimuth, float), np.asarray(elevation, float)]
    P = P[:: max(1, len(P) // samples)]
    if not np.allclose(P[-1], P[0]):
        P = np.vstack([P, P[:1]])
    a, b = P[:-1], P[1:]
    eps = 1e-9
    out = []
    for i in range(len(a) - 2):
        c, d = a[i + 2 :], b[i + 2 :]
        r, s = b[i] - a[i], d - c
        den = r[0] * s[:, 1] - r[1] * s[:, 0]
        q = c - a[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (q[:, 0] * s[:, 1] - q[:, 1] * s[:, 0]) / den
            u = (q[:, 0] * r[1] - q[:, 1] * r[0]) / den
        inside = (t >= -eps) & (t < 1 - eps) & (u >= -eps) & (u < 1 - eps)
        hit = (np.abs(den) > eps * np.linalg.norm(r) * np.linalg.norm(s, axis=1)) & inside
        out += [tuple(float(v) for v in a[i] + tt * r) for tt in t[hit]]
    return out
