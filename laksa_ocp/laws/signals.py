"""Scalar signals of physical time for open-loop laws and targets."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca


class Signal(ABC):
    """A scalar function of physical time (SI in, SI out)."""

    @abstractmethod
    def __call__(self, t: ca.SX) -> ca.SX: ...


@dataclass(frozen=True)
class Constant(Signal):
    """``value``."""

    value: float

    def __call__(self, t: ca.SX) -> ca.SX:
        return ca.SX(self.value) + 0 * t


@dataclass(frozen=True)
class TanhRamp(Signal):
    """``initial + (final - initial) (1 + tanh((t - start)/rise)) / 2`` (LAKSA pull-up)."""

    initial: float
    final: float
    start: float
    rise: float

    def __call__(self, t: ca.SX) -> ca.SX:
        return self.initial + (self.final - self.initial) * (1 + ca.tanh((t - self.start) / self.rise)) / 2


@dataclass(frozen=True)
class Sinusoid(Signal):
    """``offset + amplitude sin(omega t + phase)``."""

    amplitude: float
    omega: float
    offset: float = 0.0
    phase: float = 0.0

    def __call__(self, t: ca.SX) -> ca.SX:
        return self.offset + self.amplitude * ca.sin(self.omega * t + self.phase)
