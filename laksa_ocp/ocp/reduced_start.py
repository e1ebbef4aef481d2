"""Cold starts from the optimum of a reduced model of the same vehicle.

A large model's optimal-control problem (a rigid wing with its attitude on a massive
tether) is started from the optimum of a smaller problem of the same vehicle and cycle
solved first (a point mass with the same wing, tether and bounds): its orbit, mapped to
the large model's states, starts the homotopy near a consistent power-producing cycle
instead of a kinematic circle. The map from one model to the other is a registered
converter (:data:`REDUCED_CONVERTERS`, filled by :mod:`laksa_ocp.registry`).

Declared in a problem file as::

    [ocp.guess]
    from = "reduced_model"
    problem = "point_mass/ap2_pumping"     # a bundled problem or a path (relative to this file)
    lift_curve = [0.5526, 5.0676]          # C_L = a + b alpha of the large model's wing

The reduced problem's own ``[ocp]`` section is solved as declared (without refinement);
its orbit is sampled uniformly over its period and stretched to the large problem's
horizon guess.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import ProblemError
from ..mechanics.periodic_paths import periodic_derivative
from ..model import Model
from .chains import ControlChains
from .orbit_guess import periodic_sampler

log = logging.getLogger(__name__)

#: ``(model, p, signals, period, start) -> (Y, windings)``: the large model's states at the
#: samples ``signals`` (SI series of the reduced optimum, uniform over the dimensionless
#: ``period``), and the angles that wind over it
ReducedConverter = Callable[..., tuple[np.ndarray, dict[str, int]]]
#: converters by (reduced model name, model name)
REDUCED_CONVERTERS: dict[tuple[str, str], ReducedConverter] = {}

#: samples of the reduced orbit over one period
SAMPLES = 256


@dataclass(frozen=True)
class ReducedStart:
    """Where a reduced-model cold start comes from.

    Attributes
    ----------
    problem
        The reduced problem: a bundled problem name or a TOML path (a relative path is
        taken from the folder of ``file``).
    lift_curve
        ``(a, b)`` of the large model's lift coefficient ``C_L = a + b alpha`` (alpha in
        rad): a reduced model's lift coefficient becomes the wing's angle of attack.
    file
        The problem file that declares it (for relative paths and error messages).
    """

    problem: str
    lift_curve: tuple[float, float] = (0.0, 2 * np.pi)
    file: str | None = None

    def __post_init__(self) -> None:
        if not self.lift_curve[1] > 0:
            raise ValueError("lift_curve = [a, b]: the lift slope b must be positive")

    def source(self) -> str | Path:
        """The reduced problem as :func:`laksa_ocp.problems.load_problem` takes it."""
        if self.problem.endswith(".toml") and self.file is not None:
            path = Path(self.problem)
            return path if path.is_absolute() else Path(self.file).parent / path
        return self.problem


def solve_reduced(start: ReducedStart, perturbation: float = 0.0, seed: int | None = None) -> Any:
    """The reduced problem's optimum on its declared grid (``perturbation``/``seed`` perturb
    its cold start, as :func:`~laksa_ocp.ocp.problem_setup.solve_problem` does)."""
    from ..problems import load_problem  # the problems module imports this one's users

    reduced = load_problem(start.source())
    if reduced.ocp is None:
        raise ProblemError(
            f"the reduced problem '{start.problem}' has no [ocp] section",
            file=start.file,
            key="ocp.guess.problem",
        )
    from .problem_setup import solve_problem

    sol = solve_problem(reduced, refine=0, perturbation=perturbation, seed=seed or None)
    if not sol.success:
        raise ProblemError(
            f"the reduced problem '{start.problem}' did not converge ({sol.status}); it is the cold "
            "start of this problem",
            file=start.file,
            key="ocp.guess.problem",
        )
    log.info(
        "reduced model cold start: %s, %.6g at %.3f s, %d iterations",
        start.problem,
        sol.objective,
        sol.period,
        sol.stats["iterations"],
    )
    return sol


def uniform_signals(trajectory: Any, period_tau: float, samples: int = SAMPLES) -> dict[str, np.ndarray]:
    """Every SI signal of a periodic node trajectory at ``samples`` equally spaced times
    ``k period / samples`` (linear interpolation; the last node closes the period)."""
    tau = np.asarray(trajectory.tau, float) - float(trajectory.tau[0])
    grid = np.arange(samples) * period_tau / samples
    out = {}
    for name, series in trajectory.signals.items():
        y = np.asarray(series, float)
        if y.ndim == 1:
            out[name] = np.interp(grid, tau, y)
        else:
            out[name] = np.column_stack([np.interp(grid, tau, y[:, j]) for j in range(y.shape[1])])
    return out


def reduced_sampler(
    model: Model,
    p: np.ndarray,
    start: ReducedStart,
    chains: ControlChains,
    nominal: np.ndarray,
    horizon_tau: float,
    *,
    perturbation: float = 0.0,
    seed: int | None = None,
) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """``sample(tau) -> (x, v)`` of the large problem from the reduced optimum.

    ``chains``: the large problem's control chains; ``nominal``: its model's
    (dimensionless) control vector, the value of every chain level that the reduced
    orbit does not give. A chain state is the reduced signal of the same name; a
    decision whose level below is such a signal is that level's periodic derivative.
    """
    sol = solve_reduced(start, perturbation, seed)
    reduced = sol.transcription.model
    key = (reduced.name, model.name)
    if key not in REDUCED_CONVERTERS:
        raise ProblemError(
            f"no converter from a '{reduced.name}' optimum to '{model.name}' states (registered: "
            f"{', '.join(f'{a} -> {b}' for a, b in sorted(REDUCED_CONVERTERS)) or 'none'})",
            file=start.file,
            key="ocp.guess.problem",
        )
    _, time_scale, _ = model.reference_scales(p)
    period = sol.period / time_scale
    signals = uniform_signals(sol.trajectory, sol.period / sol.trajectory.time_scale)
    Y, windings = REDUCED_CONVERTERS[key](model, p, signals, period, start)
    offsets = np.zeros(model.n_states)
    for name, turns in windings.items():
        offsets[model.state_index(name)] = 2 * np.pi * turns

    def level(name: str) -> np.ndarray:
        if name in signals:
            return np.asarray(signals[name], float) / model.si_factor(chains.quantity(name), p)
        u = nominal[model.control_index(name)] if chains.is_model_control(name) else 0.0
        return np.full(SAMPLES, float(u))

    Z = np.column_stack([level(n) for n in chains.state_names] or [np.zeros(SAMPLES)])
    V = []
    for ch in chains.chains:
        below = ch[-2] if len(ch) > 1 else None
        V.append(periodic_derivative(level(below), period) if below in signals else level(ch[-1]))
    V = np.column_stack(V or [np.zeros(SAMPLES)])
    nz, nv = len(chains.state_names), len(chains.chains)
    along = periodic_sampler(Y, period, offsets)
    zs = periodic_sampler(Z, period, np.zeros(Z.shape[1]))
    vs = periodic_sampler(V, period, np.zeros(V.shape[1]))
    stretch = period / horizon_tau  # the horizon guess may differ from the reduced period

    def sample(s: float) -> tuple[np.ndarray, np.ndarray]:
        t = s * stretch
        return np.concatenate([along(t), zs(t)[:nz]]), vs(t)[:nv]

    return sample
