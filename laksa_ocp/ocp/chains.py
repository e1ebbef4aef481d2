"""Control rate chains: controls whose derivatives the dynamics need become states.

From a model's ``derivative_of`` links, each base control ``c`` forms a chain
``c, c', c'', ...``. In an optimal-control problem every level but the highest is a
state and the highest derivative is the (piecewise-constant) decision variable, so every
``u, u', u''`` the dynamics see is consistent.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..model import Model


@dataclass(frozen=True)
class ControlChains:
    """The chains of a model's controls."""

    model: Model
    chains: tuple[tuple[str, ...], ...]

    @classmethod
    def of(cls, model: Model) -> ControlChains:
        rate_of = {c.derivative_of: c.name for c in model.controls if c.derivative_of}
        chains = []
        for c in model.controls:
            if c.derivative_of is None:
                levels = [c.name]
                while levels[-1] in rate_of:
                    levels.append(rate_of[levels[-1]])
                chains.append(tuple(levels))
        return cls(model, tuple(chains))

    @property
    def state_names(self) -> list[str]:
        """Chain levels that are states (all but the highest of each chain)."""
        return [n for ch in self.chains for n in ch[:-1]]

    @property
    def decision_names(self) -> list[str]:
        """Highest level of each chain (the decision variables)."""
        return [ch[-1] for ch in self.chains]

    def quantity(self, name: str) -> str:
        return self.model.controls[self.model.control_index(name)].quantity

    def controls(self, z: ca.SX, v: ca.SX) -> ca.SX:
        """Model control vector from chain states ``z`` and decisions ``v``."""
        m = self.model
        u = [ca.SX(0)] * m.n_controls
        for i, n in enumerate(self.state_names):
            u[m.control_index(n)] = z[i]
        for i, n in enumerate(self.decision_names):
            u[m.control_index(n)] = v[i]
        return ca.vertcat(*u)

    def derivatives(self, z: ca.SX, v: ca.SX) -> ca.SX:
        """Time derivative of the chain states."""
        zi = {n: z[i] for i, n in enumerate(self.state_names)}
        vi = {n: v[i] for i, n in enumerate(self.decision_names)}
        out = []
        for ch in self.chains:
            for level in ch[1:]:
                out.append(zi.get(level, vi.get(level)))
        return ca.vertcat(*out) if out else ca.SX(0, 1)
