"""LAKSA's wind models (Earth axes, dimensionless, blowing towards -x_E).

* ``"uniform"`` (LAKSA type 0): ``v_w = -vw (1, 0, 0)``.
* ``"shear_gust"`` (LAKSA type 1): ``v_w = -vw (H/h0)**a (1 + eps sin(Omega tau)) (1, 0, 0)``
  with ``H`` the altitude of the point where it is evaluated.
"""

from __future__ import annotations

import casadi as ca

WIND_TYPES = ("uniform", "shear_gust")
LAKSA_WIND_TYPE = {0: "uniform", 1: "shear_gust"}


def wind_velocity(
    kind: str,
    tau: ca.SX,
    altitude: ca.SX,
    *,
    speed: ca.SX,
    shear_exponent: ca.SX = 0,
    reference_height: ca.SX = 1,
    gust_amplitude: ca.SX = 0,
    gust_frequency: ca.SX = 0,
    min_altitude: float | None = None,
) -> ca.SX:
    """Wind velocity in Earth axes.

    Parameters
    ----------
    kind
        One of :data:`WIND_TYPES`.
    tau
        Dimensionless time.
    altitude
        Dimensionless altitude ``H = -z`` of the evaluation point.
    speed, shear_exponent, reference_height, gust_amplitude, gust_frequency
        Dimensionless wind parameters.
    min_altitude
        If given, the altitude is floored at this value (keeps the shear law finite and
        differentiable near the ground, useful in optimisation); LAKSA has no floor.
    """
    if kind == "uniform":
        magnitude = speed
    elif kind == "shear_gust":
        H = altitude if min_altitude is None else ca.fmax(altitude, min_altitude)
        magnitude = (
            speed
            * (H / reference_height) ** shear_exponent
            * (1 + gust_amplitude * ca.sin(gust_frequency * tau))
        )
    else:
        raise ValueError(f"unknown wind type '{kind}'; allowed: {', '.join(WIND_TYPES)}")
    return ca.vertcat(-magnitude, 0, 0)
