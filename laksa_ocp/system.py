"""A model closed by a control law: the object every analysis integrates.

The closed-loop state is ``x = [y; z]`` (model states in LAKSA order, then the law's
states) and its derivative ``dx/dtau = f(tau, x, p)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .laws.base import ControlLaw, LawContext
from .laws.open_loop import ConstantControls
from .model import Model


@dataclass(frozen=True)
class System:
    """A :class:`Model` with a :class:`ControlLaw` applied.

    Attributes
    ----------
    model
        The open-loop model.
    law
        The control law (default: nominal constant controls).
    """

    model: Model
    law: ControlLaw = ConstantControls()

    @property
    def state_names(self) -> list[str]:
        return self.model.state_names + list(self.law.state_names)

    @property
    def n_states(self) -> int:
        return self.model.n_states + len(self.law.state_names)

    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        m = self.model
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", self.n_states)
        p = ca.SX.sym("p", m.n_parameters)
        y, z = x[: m.n_states], x[m.n_states :]
        expr = self.law.build(LawContext(m, tau, y, z, p))
        ydot = m.ode(tau, y, expr.u, p)
        xdot = ca.vertcat(ydot, expr.zdot)
        args, names = [tau, x, p], ["tau", "x", "p"]
        outs = m.output_function(tau, y, expr.u, p)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return {
            "rhs": ca.Function("rhs", args, [xdot], names, ["xdot"]),
            "controls": ca.Function("controls", args, [expr.u], names, ["u"]),
            "outputs": ca.Function("outputs", args, list(outs), names, m.output_names),
        }

    @property
    def rhs(self) -> ca.Function:
        """``Function(tau, x, p) -> xdot``."""
        return self._functions["rhs"]

    @property
    def controls(self) -> ca.Function:
        """``Function(tau, x, p) -> u`` (dimensionless controls the law applies)."""
        return self._functions["controls"]

    @property
    def outputs(self) -> ca.Function:
        """``Function(tau, x, p) -> model outputs`` (dimensionless)."""
        return self._functions["outputs"]

    def evaluate_rhs(self, tau: float, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Numeric ``dx/dtau``."""
        return np.asarray(self.rhs(tau, x, p)).ravel()
