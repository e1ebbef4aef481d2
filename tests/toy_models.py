"""Small models with known answers for the optimal-control tests: one coordinate ``x``
driven by one control, ``mass * x'' = force(t, x, x', u)``."""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import numpy as np

from laksa_ocp.model import Model, Variable
from laksa_ocp.ocp.chains import ControlChains
from laksa_ocp.ocp.collocation import Guess
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.scheme import collocation_scheme

#: outputs a toy model can declare: name -> (description, expression of (y, u))
OUTPUTS: dict[str, tuple[str, Callable]] = {
    "x_squared": ("x^2", lambda y, u: y[0] ** 2),
    "push_squared": ("u^2", lambda y, u: u[0] ** 2),
}


def one_dof_model(
    name: str,
    force: Callable,
    *,
    mass: float = 1.0,
    control_quantity: str = "acceleration",
    outputs: tuple[str, ...] = ("x_squared", "push_squared"),
) -> Model:
    """A one-coordinate model: states ``(x, x_dot)``, control ``push``, implicit form
    ``diag(1, mass) ydot = (x_dot, force(t, y, u))``, unit reference scales."""
    t, y, u, p = ca.SX.sym("t"), ca.SX.sym("y", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 0)
    f = ca.vertcat(y[1], force(t, y, u))
    args = [t, y, u, p]
    return Model(
        name=name,
        states=(Variable("x", "length", "position"), Variable("x_dot", "velocity", "velocity")),
        controls=(Variable("push", control_quantity, f"applied {control_quantity}"),),
        parameters=(),
        outputs=tuple(Variable(k, "dimensionless", OUTPUTS[k][0]) for k in outputs),
        ode=ca.Function("ode", args, [ca.vertcat(f[0], f[1] / mass)]),
        implicit=ca.Function("imp", args, [ca.diag(ca.SX([1.0, mass])), f]),
        output_function=ca.Function("out", args, [OUTPUTS[k][1](y, u) for k in outputs]),
        scales=ca.Function("scales", [p], [1.0, 1.0, 1.0]),
        n_coordinates=1,
        nominal_controls={"push": 0.0},
        trim_guess=(0.0, 0.0),
        citation="test model",
    )


def push_orbit(model: Model, X: np.ndarray, V: np.ndarray, T: float, degree: int = 3) -> OptimalOrbit:
    """An ``OptimalOrbit`` of a :func:`one_dof_model` (free control ``push``) from node
    arrays ``X`` (intervals x 2 x degree+1) and decisions ``V`` (intervals x 1), Radau
    collocation on equal intervals; it need not solve the dynamics."""
    N = len(X)
    return OptimalOrbit(
        model=model,
        p=np.zeros(0),
        chains=ControlChains.of(model),
        free_controls=("push",),
        scheme=collocation_scheme(degree, "radau"),
        fractions=np.full(N, 1.0 / N),
        nodes=Guess(X=X, XN=X[0, :, 0].copy(), V=V, T=T),
    )
