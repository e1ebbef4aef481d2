"""A small model with known answers for the identification tests: a forced, damped
oscillator ``m x'' = -k x - c x' + b u`` whose four coefficients are parameters."""

from __future__ import annotations

import casadi as ca
import numpy as np

from laksa_ocp.control_laws import OpenLoop, Signal
from laksa_ocp.model import Model, Variable
from laksa_ocp.parameters import ParameterSet, ParameterSpec
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System

SPECS = (
    ParameterSpec("plant.mass", "kg", "mass m", 0, positive=True),
    ParameterSpec("plant.stiffness", "N", "stiffness k (per unit length scale)", 0),
    ParameterSpec("plant.damping", "-", "damping c"),
    ParameterSpec("plant.gain", "-", "control gain b"),
)
TRUE = {"plant.mass": 2.0, "plant.stiffness": 8.0, "plant.damping": 0.6, "plant.gain": 3.0}


def oscillator() -> Model:
    """States ``(x, x_dot)``, control ``push`` (with its rate ``push_rate``, unused by the
    dynamics), outputs ``spring_force = k x`` and ``x_doubled = 2 x``; unit reference scales."""
    t, y, u, p = ca.SX.sym("t"), ca.SX.sym("y", 2), ca.SX.sym("u", 2), ca.SX.sym("p", 4)
    m, k, c, b = (p[i] for i in range(4))
    f = ca.vertcat(y[1], -k * y[0] - c * y[1] + b * u[0])
    args = [t, y, u, p]
    return Model(
        name="oscillator",
        states=(Variable("x", "length", "position"), Variable("x_dot", "velocity", "velocity")),
        controls=(
            Variable("push", "force", "applied force"),
            Variable("push_rate", "rate", "its rate", derivative_of="push"),
        ),
        parameters=SPECS,
        outputs=(
            Variable("spring_force", "force", "k x"),
            Variable("x_doubled", "length", "2 x"),
        ),
        ode=ca.Function("ode", args, [ca.vertcat(f[0], f[1] / m)]),
        implicit=ca.Function("imp", args, [ca.diag(ca.vertcat(1, m)), f]),
        output_function=ca.Function("out", args, [k * y[0], 2 * y[0]]),
        scales=ca.Function("scales", [p], [1.0, 1.0, 1.0]),
        n_coordinates=1,
        nominal_controls={"push": 0.0},
        trim_guess=(0.0, 0.0),
        citation="test model",
    )


def parameters(values: dict[str, float] | None = None) -> ParameterSet:
    return ParameterSet(SPECS, {**TRUE, **(values or {})}, source="oscillator test values")


class TwoTone(Signal):
    """Two sinusoids: ``0.8 sin(1.3 t) + 0.5 sin(3.1 t + 0.4)``."""

    def __call__(self, t):
        return 0.8 * ca.sin(1.3 * t) + 0.5 * ca.sin(3.1 * t + 0.4)


def flight(duration: float = 8.0, rate: float = 20.0):
    """A simulated flight of the oscillator with the true parameters (a two-tone push)."""
    from laksa_ocp.flight_data import FlightData

    model = oscillator()

    law = OpenLoop({"push": TwoTone()})
    t = np.arange(0.0, duration + 0.5 / rate, 1.0 / rate)
    traj = simulate(System(model, law), parameters().vector(), np.array([0.3, 0.0]), t, SimulationOptions())
    return model, FlightData.from_trajectory(traj, source="oscillator flight")
