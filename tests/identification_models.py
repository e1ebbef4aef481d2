"""A small model with known answers for the identification tests: a forced, damped
oscillator ``m x'' = -k x - c x' + b u`` whose four coefficients are parameters."""

from __future__ import annotations

import casadi as ca
import numpy as np

from laksa_ocp.laws import OpenLoop, Signal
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


def kite_flight(
    problem: str,
    *,
    end: float,
    start: float = 0.0,
    noise: dict | None = None,
    seed: int = 0,
    rate: float = 50.0,
    law=None,
):
    """A synthetic flight of a bundled problem with its bundled (true) parameters:
    simulated from its initial state, sampled at ``rate`` Hz, the window
    ``[start, end]`` seconds kept, noise added with ``seed``."""
    import laksa_ocp as lk
    from laksa_ocp.flight_data import FlightData

    truth = lk.load_problem(problem)
    if law is not None:
        truth.law = law
    T = truth.time_scale
    traj = truth.simulate(end=end / T, step=1.0 / rate / T)
    assert traj.completed, traj.message
    data = FlightData.from_trajectory(traj).window(start, end)
    return (data.with_noise(noise, seed=seed) if noise else data), truth.parameters


def start_problem(problem: str, free: list[str], factors: list[float]):
    """The bundled problem with its free parameters moved off by ``factors`` (the true
    values are not kept anywhere in it)."""
    import laksa_ocp as lk

    prob = lk.load_problem(problem)
    prob.parameters = prob.parameters.replace(
        {k: prob.parameters[k] * f for k, f in zip(free, factors, strict=True)}, source="start values"
    )
    return prob
