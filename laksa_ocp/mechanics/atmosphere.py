"""Air density with altitude: constant (LAKSA) or the ISA troposphere."""

from __future__ import annotations

import casadi as ca

#: ISA troposphere: sea-level temperature (K), lapse rate (K/m), gas constant of air (J/kg/K)
ISA_T0, ISA_LAPSE, ISA_R = 288.15, 0.0065, 287.053

#: density laws of :func:`density_ratio`
ATMOSPHERES = ("constant", "isa")


def isa_density_ratio(altitude: ca.SX, gravity: ca.SX) -> ca.SX:
    """``rho(z)/rho(0)`` of the ISA troposphere at ``altitude`` (m) above the reference.

    ``rho(z) = rho_0 (1 - 0.0065 z/288.15)**(g/(0.0065 * 287.053) - 1)``.
    """
    return (1 - ISA_LAPSE * altitude / ISA_T0) ** (gravity / (ISA_LAPSE * ISA_R) - 1)


def density_ratio(kind: str, altitude: ca.SX, gravity: ca.SX) -> ca.SX | float:
    """``rho(z)/rho(0)`` of the atmosphere ``kind`` (one of :data:`ATMOSPHERES`)."""
    if kind == "constant":
        return 1.0
    if kind == "isa":
        return isa_density_ratio(altitude, gravity)
    raise ValueError(f"unknown atmosphere '{kind}'; allowed: {', '.join(ATMOSPHERES)}")
