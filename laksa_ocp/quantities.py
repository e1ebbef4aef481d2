"""Physical quantities, their SI units and their dimensionless scales.

Every model works internally in LAKSA's dimensionless variables built on three reference
scales: a length ``L``, a time ``T`` (``sqrt(L/g)``) and a force ``F`` (``m g``). A quantity
is a product ``L**a * T**b * F**c``; its SI value is the dimensionless value times that
scale.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Quantity:
    """A physical quantity: its SI unit and its exponents of (length, time, force)."""

    name: str
    unit: str
    length: int = 0
    time: int = 0
    force: int = 0

    def scale(self, length: float, time: float, force: float) -> float:
        """Factor that turns a dimensionless value of this quantity into SI."""
        return length**self.length * time**self.time * force**self.force


_QUANTITIES = [
    Quantity("dimensionless", "-"),
    Quantity("angle", "rad"),
    Quantity("length", "m", length=1),
    Quantity("time", "s", time=1),
    Quantity("velocity", "m/s", length=1, time=-1),
    Quantity("acceleration", "m/s^2", length=1, time=-2),
    Quantity("angular_velocity", "rad/s", time=-1),
    Quantity("angular_acceleration", "rad/s^2", time=-2),
    Quantity("rate", "1/s", time=-1),
    Quantity("rate2", "1/s^2", time=-2),
    Quantity("rate3", "1/s^3", time=-3),
    Quantity("jerk", "m/s^3", length=1, time=-3),
    Quantity("angular_jerk", "rad/s^3", time=-3),
    Quantity("force", "N", force=1),
    Quantity("moment", "N m", length=1, force=1),
    Quantity("energy", "J", length=1, force=1),
    Quantity("power", "W", length=1, time=-1, force=1),
    Quantity("angular_momentum", "N m s", length=1, time=1, force=1),
    Quantity("mass", "kg", length=-1, time=2, force=1),
    Quantity("inertia", "kg m^2", length=1, time=2, force=1),
]

QUANTITIES: dict[str, Quantity] = {q.name: q for q in _QUANTITIES}


def quantity(name: str) -> Quantity:
    """Return the quantity called ``name``.

    Raises
    ------
    KeyError
        If the name is not one of :data:`QUANTITIES`.
    """
    try:
        return QUANTITIES[name]
    except KeyError:
        raise KeyError(f"unknown quantity '{name}'; known: {sorted(QUANTITIES)}") from None
