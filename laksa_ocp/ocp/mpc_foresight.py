"""What a controller that knew the future could do: the best flight on the perturbed plant.

A tracking NMPC on a perturbed plant may fail for two different reasons: its own
(a short horizon, a model that does not know the disturbance, one SQP iteration per
sample) or the plant's (no decisions within the actuator limits keep the vehicle
within its bounds). :func:`fly_with_foresight` separates them: it solves the
optimal-control problem that a controller with perfect knowledge faces::

    min  mean over the periods flown of  sum_i ((x_i - x*_i) / scale_i)^2
    s.t. the *plant's* dynamics (its wind law, gust included as the known function of
         time it is in the model, its parameters), from the orbit's initial state,
         every declared bound (states and outputs hard, as in the OCP),
         the decisions within the limits (e.g. 1.5 times their optimal peak),

by direct collocation on the OCP layer (:class:`~laksa_ocp.ocp.collocation.Transcription`,
the problem's own spec made non-periodic with the initial state fixed, IPOPT), started
from the orbit repeated over the horizon. ``x*`` is the orbit, ``scale_i`` its state
scales (the NMPC's relative deviation; or, ``tracking="nodes"``, the homotopy's
unscaled node tracking of :mod:`laksa_ocp.ocp.homotopy`). The decisions are piecewise constant
per collocation interval, coarser than the NMPC's samples when there are fewer intervals
than samples: a flight found here is one the NMPC's finer decisions can also fly.

A converged solve shows that the limits allow the flight (a reachable target for the
NMPC); IPOPT's verdict of local infeasibility (or a failed solve whose worst violated
constraint is a bound) is the measured reason it cannot be flown, local to the start:
:func:`foresight_scan` repeats the solve for several limit factors to find where it
becomes possible.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..laws.signals import Signal
from .collocation import Transcription, guess_from_samples
from .flight import PlantSpec
from .layout import Guess
from .reference import OptimalOrbit
from .solve import build_solver, resimulate, run_stage, structured_derivatives
from .spec import Bound, Collocation, Homotopy, Horizon, OcpSpec, Refinement, Term

#: IPOPT statuses that count as a flight found
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: what the foresight flight minimises (see :func:`fly_with_foresight`)
TRACKING = ("scaled", "nodes")


@dataclass(frozen=True)
class OrbitState(Signal):
    """State ``index`` of an orbit as a signal of physical time (SI in and out)."""

    orbit: OptimalOrbit
    index: int

    def __call__(self, t: ca.SX) -> ca.SX:
        o = self.orbit
        si = o.model.si_factor(o.state_quantity(o.state_names[self.index]), o.p)
        return o.x.symbolic(t / o.time_scale)[self.index] * si


def scaled_tracking(orbit: OptimalOrbit) -> tuple[Term, ...]:
    """Objective terms: the time mean of the squared deviation of every model state
    from ``orbit``, each divided by the square of its state scale (SI) -- the mean
    square of the NMPC's relative deviation, in continuous time."""
    scales = orbit.state_scales() * orbit.si_factors()
    return tuple(
        Term(
            "tracking",
            weight=1.0 / scales[i] ** 2,
            options={"variable": name, "reference": OrbitState(orbit, i)},
        )
        for i, name in enumerate(orbit.model.state_names)
    )


@dataclass
class ForesightFlight:
    """The best flight on the perturbed plant with the future known.

    Attributes
    ----------
    factor
        Decision limits in units of their optimal peak (``nan`` for explicit limits).
    periods
        Periods of the horizon.
    status
        IPOPT's return status (of the scaled tracking when it converged, else of the
        node tracking).
    iterations
        IPOPT iterations (all stages).
    stages
        ``(objective, status)`` of each IPOPT run: ``"nodes"`` from the orbit, then
        ``"scaled"`` from its flight (kept only when it converged).
    cpu_s
        CPU time of the build and the solve [s].
    rms_deviation, max_deviation
        Deviation of the flown states from the orbit at the nodes, relative to the
        orbit's state scales (as the NMPC's RMS deviation).
    peak_used
        Largest decision magnitude of the flight, in units of its peak on the orbit
        whose peaks set the limits (``nan`` where every such peak is zero).
    at_limit
        Fraction of the intervals with some decision within 1e-6 (relative) of its limit.
    resimulation_error
        Largest relative mismatch at the interval ends when each interval is integrated
        from its node with its decisions (CVODES, the plant's dynamics): the
        collocation's own error, which a flight found must keep small (``nan`` when no
        flight was found).
    worst
        The worst-violated constraints ``(name, violation)`` at the last iterate (empty
        when every one holds within IPOPT's tolerance).
    nodes
        The last iterate (dimensionless node values, :class:`~laksa_ocp.ocp.layout.Guess`).
    """

    factor: float
    periods: float
    status: str
    iterations: int
    stages: list[tuple[str, str]]
    cpu_s: float
    rms_deviation: float
    max_deviation: float
    peak_used: float
    at_limit: float
    resimulation_error: float = float("nan")
    worst: list[tuple[str, float]] = field(default_factory=list)
    nodes: Guess | None = field(default=None, repr=False)
    transcription: Transcription | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        """IPOPT converged: the flight exists within every bound and limit."""
        return self.status in SOLVED

    def summary(self) -> str:
        """One line: verdict, deviation, decisions used, cost."""
        verdict = "flies" if self.success else "no flight found"
        worst = (
            "" if self.success or not self.worst else f"; worst {self.worst[0][0]} by {self.worst[0][1]:.3g}"
        )
        return (
            f"limits {f'{self.factor:g}x' if np.isfinite(self.factor) else 'given'}, "
            f"{self.periods:g} periods: {verdict} ({', '.join(f'{k} {v}' for k, v in self.stages)}, "
            f"{self.iterations} iterations, {self.cpu_s:.1f} s CPU); RMS deviation {self.rms_deviation:.3g}, "
            f"max {self.max_deviation:.3g}; peak decision {self.peak_used:.2f}x, "
            f"{100 * self.at_limit:.0f} % of intervals at a limit; "
            f"re-simulated interval mismatch {self.resimulation_error:.2g}{worst}"
        )


def peak_limits(orbit: OptimalOrbit, factor: float) -> tuple[np.ndarray, np.ndarray]:
    """``factor`` times the peak of every decision on ``orbit`` (dimensionless, all
    decisions; those of the controls not optimised are zero)."""
    peak = np.max(np.abs(orbit.nodes.V), axis=0)
    return -factor * peak, factor * peak


def foresight_spec(
    orbit: OptimalOrbit,
    spec: OcpSpec,
    *,
    periods: float,
    intervals_per_period: int,
    limits: tuple[np.ndarray, np.ndarray],
) -> OcpSpec:
    """``spec`` made the fixed-start flight of ``periods`` periods: not periodic, no
    phase fix or waypoints, every state fixed at the orbit's ``tau = 0`` value, the
    free decisions bounded by ``limits`` (intersected with any declared bound on them),
    the horizon ``periods`` times the orbit's period, ``intervals_per_period`` uniform
    intervals per period."""
    lo, hi = (np.asarray(a, float).ravel() for a in limits)
    names = orbit.chains.decision_names
    if lo.size != len(names) or hi.size != len(names):
        raise ValueError(f"limits need one entry per decision {names}, got {lo.size} and {hi.size}")
    n = int(round(periods * intervals_per_period))
    if n < 1 or abs(n - periods * intervals_per_period) > 1e-9:
        raise ValueError(
            "periods x intervals_per_period must be a positive integer, "
            f"got {periods} x {intervals_per_period}"
        )
    declared = {b.name: b for b in spec.bounds}
    bounds = [b for b in spec.bounds if b.name not in names]
    for j in orbit.free_decisions:
        name = names[j]
        si = abs(orbit.model.si_factor(orbit.chains.quantity(name), orbit.p))
        b = declared.get(name, Bound(name))
        bounds.append(Bound(name, max(b.lower, lo[j] * si), min(b.upper, hi[j] * si)))
    x0 = np.asarray(orbit.nodes.X[0, :, 0], float)
    initial = {
        name: float(x0[i]) * orbit.model.si_factor(orbit.state_quantity(name), orbit.p)
        for i, name in enumerate(orbit.state_names)
    }
    T = orbit.period * orbit.time_scale
    return replace(
        spec,
        periodic=False,
        phase_fix=None,
        waypoints=(),
        initial=initial,
        final={},
        windings={},
        half_period_mirror=(),
        horizon=Horizon(fixed=periods * T),
        bounds=tuple(bounds),
        collocation=Collocation(intervals=n, degree=spec.collocation.degree, scheme=spec.collocation.scheme),
        homotopy=Homotopy(),
        refinement=Refinement(),
    )


def fly_with_foresight(
    orbit: OptimalOrbit,
    spec: OcpSpec,
    *,
    factor: float | None = 1.5,
    limits: tuple[np.ndarray, np.ndarray] | None = None,
    peaks_of: OptimalOrbit | None = None,
    periods: float = 2,
    intervals_per_period: int | None = None,
    plant: PlantSpec | None = None,
    wind: str | None = None,
    parameters: Mapping[str, float] | None = None,
    parameter_factors: Mapping[str, float] | None = None,
    tracking: str = "scaled",
    tracking_weight: float = 1.0,
) -> ForesightFlight:
    """The flight closest to ``orbit`` on the perturbed plant, knowing its future.

    Parameters
    ----------
    orbit
        The orbit tracked (e.g. the re-planned one); its model and parameters are
        replaced by the plant's.
    spec
        The problem's OCP spec (its bounds, collocation degree and solver settings).
    factor, limits
        Decision limits: ``factor`` times the peaks of ``peaks_of`` (default ``orbit``),
        or explicit dimensionless ``(lower, upper)`` over all decisions.
    periods, intervals_per_period
        Horizon, and uniform collocation intervals per period (default the orbit's).
    plant, wind, parameters, parameter_factors
        The plant (:class:`~laksa_ocp.ocp.flight.PlantSpec`, or its fields), e.g.
        ``wind="shear_gust"``, ``parameters={"environment.gust_amplitude": 0.1}``,
        ``parameter_factors={"aero.Czalpha": 1.1}``.
    tracking
        What is minimised: ``"scaled"`` the time mean of the squared deviation of every
        model state from the orbit relative to its state scale (:func:`scaled_tracking`),
        ``"nodes"`` the homotopy's ``rho |X - X*|^2`` over the dimensionless state
        nodes (every state alike, its scale ignored). ``"scaled"`` is solved from the
        ``"nodes"`` flight; when only that one converges, it is the flight returned.
    tracking_weight
        ``rho`` of ``"nodes"`` (the problem is scaled by it, its solution not).
    """
    if tracking not in TRACKING:
        raise ValueError(f"tracking must be one of {TRACKING}, got {tracking!r}")
    c0 = time.process_time()
    if limits is None:
        if factor is None:
            raise ValueError("give factor or limits")
        limits = peak_limits(peaks_of or orbit, factor)
    else:
        factor = float("nan")
    plant = plant or PlantSpec(wind=wind, parameters=parameters, parameter_factors=parameter_factors)
    n_per = intervals_per_period or len(orbit.starts)
    fspec = foresight_spec(orbit, spec, periods=periods, intervals_per_period=n_per, limits=limits)
    if tracking == "scaled":
        fspec = replace(fspec, objective=scaled_tracking(orbit))
    tr = Transcription(plant.model(orbit), plant.parameter_vector(orbit), fspec)
    T = periods * orbit.period
    guess = guess_from_samples(tr, T, lambda tau: (orbit.x(tau), orbit.v(tau)))
    solver_fn, _ = build_solver(tr, None, structured_derivatives(tr))
    w0 = tr.pack(guess)
    # the node tracking from the orbit first (s = 0), then the scaled tracking from the
    # flight it found (s = 1): from the orbit itself IPOPT's restoration ended in a
    # verdict of local infeasibility on KiteSurf where the node tracking flew
    w, stats = run_stage(tr, solver_fn, w0, tr.parameters(0.0, tracking_weight, w0))
    stages = [("nodes", str(stats.get("return_status", "unknown")))]
    iterations = int(stats.get("iter_count", -1))
    if tracking == "scaled" and stages[0][1] in SOLVED:
        w1, stats1 = run_stage(tr, solver_fn, w, tr.parameters(1.0, tracking_weight, w0))
        stages.append(("scaled", str(stats1.get("return_status", "unknown"))))
        iterations += int(stats1.get("iter_count", -1))
        if stages[-1][1] in SOLVED:
            w, stats = w1, stats1
    nodes = tr.unpack(w)
    status = stages[0][1] if len(stages) == 1 or stages[-1][1] not in SOLVED else stages[-1][1]
    mismatch = resimulate(tr, nodes, restart=True)[0] if status in SOLVED else float("nan")
    return ForesightFlight(
        factor=float(factor),
        periods=float(periods),
        status=status,
        iterations=iterations,
        stages=stages,
        cpu_s=time.process_time() - c0,
        **_deviation(orbit, tr, nodes),
        **_decision_use(orbit, peaks_of or orbit, nodes, limits),
        resimulation_error=float(mismatch),
        worst=tr.violations(stats["g"]),
        nodes=nodes,
        transcription=tr,
    )


def _deviation(orbit: OptimalOrbit, tr: Transcription, nodes: Guess) -> dict[str, float]:
    """RMS and largest node deviation of the flown states from the orbit (scaled)."""
    times = tr.node_times(nodes.T)[:, 0]
    idx = orbit.flown_indices
    ref = np.array([orbit.x(t)[idx] for t in times])
    dev = (nodes.X[:, idx, 0] - ref) / orbit.state_scales()
    return {"rms_deviation": float(np.sqrt(np.mean(dev**2))), "max_deviation": float(np.max(np.abs(dev)))}


def _decision_use(
    orbit: OptimalOrbit, peaks_of: OptimalOrbit, nodes: Guess, limits: tuple[np.ndarray, np.ndarray]
) -> dict[str, float]:
    """Largest decision in units of its peak on ``peaks_of``; share of intervals with
    a free decision at its limit."""
    dec = orbit.free_decisions
    V = nodes.V[:, dec]
    peak = np.max(np.abs(peaks_of.nodes.V[:, dec]), axis=0)
    lo, hi = (np.asarray(a, float)[dec] for a in limits)
    tol = 1e-6 * np.maximum(np.abs(hi - lo), 1e-300)
    at = np.any((V <= lo + tol) | (V >= hi - tol), axis=1)
    ratios = [np.max(np.abs(V[:, i])) / peak[i] for i in range(len(dec)) if peak[i] > 1e-12]
    used = float(max(ratios)) if ratios else float("nan")  # no peak: no unit
    return {"peak_used": used, "at_limit": float(np.mean(at))}


def foresight_scan(
    orbit: OptimalOrbit, spec: OcpSpec, factors: Sequence[float], **kwargs
) -> list[ForesightFlight]:
    """:func:`fly_with_foresight` for each limit factor (ascending order as given);
    ``kwargs`` as there."""
    return [fly_with_foresight(orbit, spec, factor=f, **kwargs) for f in factors]


def with_known_parameters(orbit: OptimalOrbit, parameters: Mapping[str, float]) -> OptimalOrbit:
    """``orbit`` whose model is given other parameter values (SI, by name), the
    reference unchanged: a controller built on it predicts with them, e.g. the plant's
    gust (``environment.gust_amplitude``: the wind ``1 + eps sin(Omega tau)`` previewed
    as the known function of time it is in the model) or a measured lift slope."""
    names = list(orbit.model.parameter_names)
    p = np.array(orbit.p, float)
    for name, value in parameters.items():
        if name not in names:
            raise KeyError(f"model '{orbit.model.name}' has no parameter '{name}'")
        p[names.index(name)] = float(value)
    return replace(orbit, p=p)


def foresight_orbit(flight: ForesightFlight, orbit: OptimalOrbit) -> OptimalOrbit:
    """The foresight flight as the reference of a tracking controller: its nodes (a
    trajectory of the plant within every limit) on ``orbit``'s model and parameters
    (the controller's, e.g. :func:`with_known_parameters` of the re-planned orbit), its
    "period" the foresight horizon (a reference for one pass, not periodic)."""
    tr = flight.transcription
    if tr is None or flight.nodes is None:
        raise ValueError("the foresight flight carries no transcription")
    return OptimalOrbit(
        model=orbit.model,
        p=np.asarray(orbit.p, float),
        chains=tr.chains,
        free_controls=orbit.free_controls,
        scheme=tr.scheme,
        fractions=np.asarray(tr.fractions, float),
        nodes=flight.nodes,
        objective_term=orbit.objective_term,
        objective=orbit.objective,
        problem=orbit.problem,
    )
