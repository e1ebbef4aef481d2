"""Control rate chains: controls whose derivatives the dynamics need become states.

From a model's ``derivative_of`` links, each base control ``c`` forms a chain
``c, c', c'', ...``. In an optimal-control problem every level but the highest is a
state and the highest derivative is the (piecewise-constant) decision variable, so every
``u, u', u''`` the dynamics see is consistent.

``extra`` more levels (named ``<highest>_dot``, ``<highest>_dot_dot``...) make the
model's highest rate a continuous state too: a decision that jumps between intervals
then no longer kicks the model's fast modes (stiff elastic lines, light bridles).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..model import Model


@dataclass(frozen=True)
class ControlChains:
    """The chains of a model's controls.

    ``chains`` are the optimised chains; every other model control is a constant
    (``constants``: dimensionless values by name, rates zero) and adds no state.
    """

    model: Model
    chains: tuple[tuple[str, ...], ...]
    #: quantity of every level that is not a model control
    extra_quantities: tuple[tuple[str, str], ...] = ()
    #: every base control of the model (optimised or not)
    base_controls: tuple[str, ...] = ()
    #: dimensionless values of the controls outside ``chains``
    constants: tuple[tuple[str, float], ...] = ()

    @classmethod
    def of(
        cls,
        model: Model,
        extra: int = 0,
        free: tuple[str, ...] | list[str] | None = None,
        constants: dict[str, float] | None = None,
    ) -> ControlChains:
        """The chains of ``model``, each extended by ``extra`` derivative levels.

        ``free``: base controls whose chains are kept (default all); the others are
        held at ``constants`` (dimensionless, default 0) with zero rates.
        """
        rate_of = {c.derivative_of: c.name for c in model.controls if c.derivative_of}
        chains, extra_q, bases, fixed = [], [], [], {}
        for c in model.controls:
            if c.derivative_of is None:
                bases.append(c.name)
                levels = [c.name]
                while levels[-1] in rate_of:
                    levels.append(rate_of[levels[-1]])
                if free is not None and c.name not in free:
                    fixed.update({n: 0.0 for n in levels})
                    fixed[c.name] = float((constants or {}).get(c.name, 0.0))
                    continue
                q = model.controls[model.control_index(levels[-1])].quantity
                for _ in range(extra):
                    q = derivative_quantity(q)
                    levels.append(f"{levels[-1]}_dot")
                    extra_q.append((levels[-1], q))
                chains.append(tuple(levels))
        return cls(model, tuple(chains), tuple(extra_q), tuple(bases), tuple(fixed.items()))

    @classmethod
    def for_spec(cls, model: Model, p, spec) -> ControlChains:
        """The chains of an :class:`~laksa_ocp.ocp.spec.OcpSpec`: its free controls,
        its extra derivative levels, the others held at ``fixed_controls`` (SI) or their
        nominal values."""
        free = tuple(spec.free_controls)
        constants = {}
        for c in model.controls:
            if c.derivative_of is None and c.name not in free:
                value = spec.fixed_controls.get(c.name, model.nominal_controls.get(c.name, 0.0))
                constants[c.name] = value / model.si_factor(c.quantity, p)
        return cls.of(model, spec.extra_derivatives, free=free, constants=constants)

    @property
    def state_names(self) -> list[str]:
        """Chain levels that are states (all but the highest of each chain)."""
        return [n for ch in self.chains for n in ch[:-1]]

    @property
    def decision_names(self) -> list[str]:
        """Highest level of each chain (the decision variables)."""
        return [ch[-1] for ch in self.chains]

    def quantity(self, name: str) -> str:
        extra = dict(self.extra_quantities)
        if name in extra:
            return extra[name]
        return self.model.controls[self.model.control_index(name)].quantity

    def is_model_control(self, name: str) -> bool:
        return name in self.model.control_names

    def controls(self, z: ca.SX, v: ca.SX) -> ca.SX:
        """Model control vector from chain states ``z`` and decisions ``v``."""
        m = self.model
        u = [ca.SX(0)] * m.n_controls
        for n, val in self.constants:
            u[m.control_index(n)] = ca.SX(val)
        for i, n in enumerate(self.state_names):
            if self.is_model_control(n):
                u[m.control_index(n)] = z[i]
        for i, n in enumerate(self.decision_names):
            if self.is_model_control(n):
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


_DERIVATIVE = {
    "dimensionless": "rate",
    "rate": "rate2",
    "rate2": "rate3",
    "angle": "angular_velocity",
    "angular_velocity": "angular_acceleration",
    "angular_acceleration": "angular_jerk",
    "length": "velocity",
    "velocity": "acceleration",
    "acceleration": "jerk",
}


def derivative_quantity(q: str) -> str:
    """Quantity of the time derivative of quantity ``q``."""
    if q not in _DERIVATIVE:
        raise ValueError(f"no derivative quantity known for '{q}'")
    return _DERIVATIVE[q]
