"""The disturbance along an optimal orbit, and the orbit re-planned for the plant's wind.

LAKSA's ``shear_gust`` wind multiplies the design wind speed by the shear factor
``(H / h0)**a`` of the altitude ``H`` and by the gust ``1 + eps sin(Omega t)``. With the
reference height ``h0`` at 10 m a kite flying at 100-300 m sees a wind far stronger than
the design wind of its orbit: a mean shift, not a small disturbance.
:func:`wind_along_orbit` measures it along an orbit (mean, lowest and highest shear
factor, the gust's amplitude and period against the cycle's).

:func:`replan_in_shear` re-solves the optimal orbit in the plant's measured wind profile
(the shear, which a controller can measure; the gust, which it cannot predict, left
out): the model rebuilt with the ``shear_gust`` wind and zero gust, the NLP built once
with the model parameters as NLP parameters, warm-started from the nominal optimum at
zero shear exponent (the same orbit) and continued in the exponent up to the plant's
(:func:`~laksa_ocp.ocp.power_curve.power_curve`). The controller's model keeps the
nominal aerodynamics: a lift-slope error of the plant stays unknown to it.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from .collocation import Transcription
from .flight import plant_model
from .mpc_model import orbit_output
from .power_curve import power_curve
from .reference import OptimalOrbit
from .solve import OcpSolution, solve

SHEAR = "environment.shear_exponent"
GUST = "environment.gust_amplitude"


@dataclass
class WindAlongOrbit:
    """The ``shear_gust`` wind at the vehicle along an orbit (SI).

    ``shear_*`` are the factors ``(H / h0)**a`` on the design wind speed (the mean over
    the period's time, the lowest and the highest); ``gust_amplitude`` the relative gust
    ``eps`` of period ``gust_period`` [s], against the cycle's ``period`` [s].
    """

    design_speed: float
    reference_height: float
    shear_exponent: float
    altitude_min: float
    altitude_mean: float
    altitude_max: float
    shear_mean: float
    shear_min: float
    shear_max: float
    gust_amplitude: float
    gust_period: float
    period: float

    @property
    def mean_speed(self) -> float:
        """Time-mean wind speed at the vehicle without the gust [m/s]."""
        return self.design_speed * self.shear_mean

    def summary(self) -> str:
        """One line: the shear factor's range and mean, the gust against the cycle."""
        v = self.design_speed
        return (
            f"design wind {v:.3g} m/s; shear (H/{self.reference_height:g} m)^{self.shear_exponent:g} "
            f"at altitude {self.altitude_min:.0f}-{self.altitude_max:.0f} m "
            f"(mean {self.altitude_mean:.0f} m): "
            f"factor {self.shear_min:.3f}-{self.shear_max:.3f}, mean {self.shear_mean:.3f} "
            f"({v * self.shear_min:.1f}-{v * self.shear_max:.1f} m/s, mean {self.mean_speed:.1f} m/s); "
            f"gust +-{100 * self.gust_amplitude:.0f} % with period {self.gust_period:.1f} s "
            f"= {self.period / self.gust_period:.2f} per cycle of {self.period:.1f} s"
        )


def _parameter(orbit: OptimalOrbit, values: Mapping[str, float], name: str) -> float:
    names = orbit.model.parameter_names
    if name not in names:
        raise KeyError(f"model '{orbit.model.name}' has no parameter '{name}'")
    return float(values.get(name, orbit.p[names.index(name)]))


def wind_along_orbit(
    orbit: OptimalOrbit, parameters: Mapping[str, float] | None = None, samples: int = 8
) -> WindAlongOrbit:
    """The ``shear_gust`` wind that the plant with ``parameters`` (SI values replacing
    the orbit's, e.g. another reference height) puts on the vehicle along ``orbit``.

    The altitude is the model's ``altitude`` output at ``samples`` points per
    interval; the means are over time (trapezoidal rule).
    """
    values = dict(parameters or {})
    for name in values:
        _parameter(orbit, values, name)
    if "altitude" not in orbit.model.output_names:
        raise ValueError(f"model '{orbit.model.name}' has no altitude output")
    tau = (orbit.starts[:, None] + orbit.lengths[:, None] * np.linspace(0, 1, samples)[None, :]).ravel()
    H = orbit_output(orbit, "altitude", samples=samples)
    h0 = _parameter(orbit, values, "environment.reference_height")
    a = _parameter(orbit, values, SHEAR)
    factor = (np.maximum(H, 0.0) / h0) ** a
    span = tau[-1] - tau[0]

    def mean(f: np.ndarray) -> float:
        return float(np.trapezoid(f, tau) / span)

    omega = _parameter(orbit, values, "environment.gust_frequency")
    return WindAlongOrbit(
        design_speed=_parameter(orbit, values, "environment.wind_speed"),
        reference_height=h0,
        shear_exponent=a,
        altitude_min=float(H.min()),
        altitude_mean=mean(H),
        altitude_max=float(H.max()),
        shear_mean=mean(factor),
        shear_min=float(factor.min()),
        shear_max=float(factor.max()),
        gust_amplitude=_parameter(orbit, values, GUST),
        gust_period=2 * np.pi / omega if omega > 0 else float("inf"),
        period=orbit.period * orbit.time_scale,
    )


def shear_problem(problem, parameters: Mapping[str, float] | None = None):
    """``problem`` with its model flying in the ``shear_gust`` wind, no gust and zero
    shear exponent (the same physics as the uniform wind), other parameters replaced by
    ``parameters`` (SI)."""
    model = plant_model(problem.model, "shear_gust")
    changes = {**dict(parameters or {}), GUST: 0.0, SHEAR: 0.0}
    params = problem.parameters.replace(changes, source=f"{problem.parameters.source}, sheared wind")
    return replace(problem, model=model, parameters=params, law=problem.law)


@dataclass
class Replan:
    """An orbit re-planned in the plant's wind profile.

    ``solution`` is the re-solved optimum at the plant's shear exponent (``None`` when
    the continuation did not reach it); ``steps`` lists ``(exponent, status)`` of every
    continuation step tried; ``cpu_s`` the CPU time of the whole re-plan.
    """

    solution: OcpSolution | None
    steps: list[tuple[float, str]]
    cpu_s: float

    @property
    def success(self) -> bool:
        """The continuation reached the plant's exponent with a converged solve."""
        return self.solution is not None and bool(self.solution.success)


def replan_in_shear(
    problem,
    nominal: OcpSolution,
    *,
    parameters: Mapping[str, float] | None = None,
    exponents: Sequence[float] | None = None,
    retries: int = 2,
) -> Replan:
    """Re-solve ``problem``'s optimal orbit in its plant's sheared wind.

    Parameters
    ----------
    problem
        The problem whose optimum ``nominal`` is (its model in the uniform wind).
    nominal
        Its converged optimum (any transcription).
    parameters
        Plant parameters (SI) replacing the problem's, e.g. the reference height.
    exponents
        The continuation's shear exponents (default four equal steps up to the plant's).
    retries
        Failed steps retried with half the step.
    """
    c0 = time.process_time()
    target = float(dict(parameters or {}).get(SHEAR, problem.parameters[SHEAR]))
    sheared = shear_problem(problem, {k: v for k, v in (parameters or {}).items() if k != SHEAR})
    spec = nominal.transcription.spec
    tr = Transcription(sheared.model, sheared.p, spec, parametric=True)
    start = solve(tr, nominal.nodes, resimulation="intervals")
    start.problem = problem.name
    steps = [(0.0, start.status)]
    if not start.success:
        return Replan(None, steps, time.process_time() - c0)
    if exponents is None:
        exponents = list(np.linspace(0, target, 5)[1:])
    curve = power_curve(sheared, list(exponents), parameter=SHEAR, start=start, retries=retries)
    for pt in curve.points:
        steps.extend(pt.tried)
    last = curve.points[-1]
    ok = last.success and abs(last.wind - target) <= 1e-12 and last.solution is not None
    if ok:  # the shared transcription back at the plant's exponent (the orbit reads its p)
        p = np.array(sheared.p, float)
        p[list(sheared.parameters).index(SHEAR)] = target
        tr.set_parameters(p)
    return Replan(last.solution if ok else None, steps, time.process_time() - c0)


def peak_ratios(orbit: OptimalOrbit, reference: OptimalOrbit) -> dict[str, float]:
    """Peak of each free decision of ``orbit`` in units of its peak on ``reference``."""
    out = {}
    for j in orbit.free_decisions:
        peak = float(np.max(np.abs(reference.nodes.V[:, j])))
        out[orbit.chains.decision_names[j]] = float(np.max(np.abs(orbit.nodes.V[:, j]))) / peak
    return out
