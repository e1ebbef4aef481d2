"""Parameter schema entries shared by the rigid-kite models: mass, geometry and inertia of
the kite, and LAKSA's twelve stability derivatives (controls and per-model terms are
declared by each model)."""

from __future__ import annotations

from ..parameters import ParameterSpec

_P = ParameterSpec


def rigid_kite_specs(prefix: str = "kite.", mass: str = "kite mass m") -> tuple[ParameterSpec, ...]:
    """Chord, span, mass, drawing sizes, reference surface and inertia tensor entries.

    Parameters
    ----------
    prefix
        Table of the entries (``"kite."``; ``""`` for per-kite tables).
    mass
        Description of the mass entry.
    """
    return (
        _P(f"{prefix}chord", "m", "mean aerodynamic chord c", 0, positive=True),
        _P(f"{prefix}span", "m", "span b", 0, positive=True),
        _P(f"{prefix}mass", "kg", mass, 0, positive=True),
        _P(f"{prefix}height", "m", "kite height h (drawing only)", 0),
        _P(f"{prefix}tip_height", "m", "z-distance from G to the tips h_g (drawing only)", 0),
        _P(f"{prefix}area", "m^2", "reference surface S", 0, positive=True),
        *inertia_specs(prefix, "x_B"),
    )


def inertia_specs(prefix: str = "kite.", axes: str = "x_B") -> tuple[ParameterSpec, ...]:
    """Principal moments and the xz product of inertia (LAKSA's sign: ``+Ixz`` in the
    tensor); ``axes`` names the body x axis in the descriptions."""
    a = axes[-1]
    return (
        _P(f"{prefix}Ix", "kg m^2", f"moment of inertia about x_{a}", 0, positive=True),
        _P(f"{prefix}Iy", "kg m^2", f"moment of inertia about y_{a}", 0, positive=True),
        _P(f"{prefix}Iz", "kg m^2", f"moment of inertia about z_{a}", 0, positive=True),
        _P(f"{prefix}Ixz", "kg m^2", "off-diagonal entry of the inertia tensor (LAKSA sign: +Ixz)"),
    )


def stability_derivative_specs(prefix: str = "aero.") -> tuple[ParameterSpec, ...]:
    """LAKSA's constant stability derivatives (rates normalised as in LAKSA, ``~``)."""
    return (
        _P(f"{prefix}Cx0", "-", "CX at zero alpha"),
        _P(f"{prefix}Cxalpha", "-", "dCX/dalpha (per rad)"),
        _P(f"{prefix}Cybeta", "-", "dCY/dbeta (per rad)"),
        _P(f"{prefix}Cz0", "-", "CZ at zero alpha"),
        _P(f"{prefix}Czalpha", "-", "dCZ/dalpha (per rad)"),
        _P(f"{prefix}Clbeta", "-", "dCl/dbeta (per rad)"),
        _P(f"{prefix}Clp", "-", "dCl/dp~"),
        _P(f"{prefix}Cm0", "-", "Cm at zero alpha"),
        _P(f"{prefix}Cmalpha", "-", "dCm/dalpha (per rad)"),
        _P(f"{prefix}Cmq", "-", "dCm/dq~"),
        _P(f"{prefix}Cnbeta", "-", "dCn/dbeta (per rad)"),
        _P(f"{prefix}Cnr", "-", "dCn/dr~"),
    )
