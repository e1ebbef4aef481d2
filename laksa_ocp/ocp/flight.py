"""Fly an optimal law: open-loop replay, closed-loop tracking, Floquet multipliers.

* :func:`fly` integrates a closed-loop :class:`~laksa_ocp.system.System` segment by
  segment between the law's breakpoints (one CVODES integrator in a scaled segment
  time serves every segment), with output samples inside each segment.
* :func:`open_loop_report` replays the optimal decisions from the optimal initial state
  for ``M`` periods: the state mismatch against the collocation nodes after one period,
  and the divergence rate (fitted exponential growth of the deviation) next to the
  largest Floquet multiplier.
* :func:`orbit_multipliers` gives the Floquet multipliers of the orbit flown open loop
  and with a feedback law (monodromy by CVODES sensitivities, :mod:`laksa_ocp.periodic`).
* :func:`tracking_run` flies the law on a perturbed plant (another wind model, changed
  parameters: a :class:`PlantSpec`) and reports the RMS tracking error and the mean
  objective.

States are the flown ones, ``x = [y; z_free]`` (see :class:`OptimalControlLaw`);
relative errors divide each state by :meth:`OptimalOrbit.state_scales`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import casadi as ca
import numpy as np

from ..docstrings import fill
from ..exceptions import SimulationError
from ..interrupts import failure_text
from ..model import Model
from ..model_builder import build_options
from ..native import BufferedCall, compilation_enabled
from ..periodic import Floquet, floquet_from_monodromy
from ..registry import MODELS, build_model
from ..results import Trajectory
from ..simulate import trajectory_from_states
from ..system import System, SystemKernels, build_kernels
from .optimal_law import OptimalControlLaw, SegmentForm
from .reference import OptimalOrbit
from .spec import Term


@dataclass(frozen=True)
class FlightOptions:
    """Integration settings of a flight.

    Attributes
    ----------
    rtol, atol
        CVODES tolerances.
    max_steps
        Maximum internal steps per segment.
    samples
        Output samples per segment (interval of the solution), >= 1.
    stop_on_ground
        Stop when the output ``altitude`` (if the model has it) is <= 0 at the end of
        a segment.
    compiled
        Fly on the compiled right-hand side and signals (``True``), interpreted
        (``False``) or as ``$LAKSA_OCP_COMPILE`` says (``None``); see
        :meth:`laksa_ocp.system.System.kernels`. Sensitivities (monodromy, Floquet
        multipliers) always use the exact symbolic Jacobian.
    multistep, iteration
        CVODES method of the flight (not of the sensitivities): ``"bdf"`` with
        ``"newton"`` iterations (default, for stiff plants) or ``"adams"`` with
        ``"functional"`` (fixed-point) iterations, which need no Jacobian: on the
        non-stiff pumping cycle (rtol 1e-10) it flew twice as fast, with the same end
        state to 5e-11.
    """

    rtol: float = 1e-10
    atol: float = 1e-12
    max_steps: int = 200_000
    samples: int = 8
    stop_on_ground: bool = True
    compiled: bool | None = None
    multistep: str = "bdf"
    iteration: str = "newton"

    def __post_init__(self) -> None:
        if not (0 < self.rtol < 1 and 0 < self.atol < 1) or self.samples < 1:
            raise ValueError("need rtol, atol in (0, 1) and samples >= 1")
        if self.multistep not in ("bdf", "adams") or self.iteration not in ("newton", "functional"):
            raise ValueError("multistep must be 'bdf' or 'adams', iteration 'newton' or 'functional'")


@dataclass
class Flight:
    """A flown trajectory and the states at the segment boundaries.

    Attributes
    ----------
    trajectory
        SI signals at the output samples (status ``"completed"`` or why it stopped).
    boundaries
        Segment boundaries reached (tau), ``(n + 1,)``.
    boundary_states
        States there, ``(n + 1, nx)``.
    wall_s
        Wall time of the integration [s].
    """

    trajectory: Trajectory
    boundaries: np.ndarray
    boundary_states: np.ndarray
    wall_s: float

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        t = self.trajectory.t
        return float(t[-1] - t[0]) / max(self.wall_s, 1e-12)


@fill
class Flyer:
    """Integrates a system between the breakpoints of its law (integrator built once).

    Parameters
    ----------
    %(closed_loop_system)s
    %(integration_options)s
    """

    def __init__(self, system: System, options: FlightOptions | None = None):
        self.system = system
        self.options = o = options or FlightOptions()
        form = getattr(system.law, "segment_form", None)
        self.segments: SegmentForm | None = form() if form is not None else None
        if self.segments is None:
            self.kernels = system.kernels(o.compiled)
        else:
            self.kernels = segment_kernels(system, self.segments, o.compiled)
        dae = self.kernels.dae
        grid = list(np.arange(1, o.samples + 1) / o.samples)
        opts = {
            "abstol": o.atol,
            "reltol": o.rtol,
            "max_num_steps": o.max_steps,
            "linear_solver": "csparse",
            # second-order terms in the sensitivities' Newton matrix change only the
            # convergence of the inner iterations, at three times the cost
            "second_order_correction": False,
        }
        flight_opts = {
            **opts,
            "linear_multistep_method": o.multistep,
            "nonlinear_solver_iteration": o.iteration,
        }
        F = ca.integrator("flight_segment", "cvodes", dae, 0.0, grid, flight_opts)
        #: the segment integrator ``(x0, p) -> xf`` at the output samples, ``p`` of
        #: :meth:`segment_parameters`
        self.integrator = F
        self._F = BufferedCall(F, ["x0", "p"], ["xf"])
        self._opts = opts
        self._jac: ca.Function | None = None

    def segment_parameters(self, a: float, c: float, p: np.ndarray) -> np.ndarray:
        """Integrator parameters of the segment ``[a, c]``: ``[a, c - a]`` and
        :meth:`kernel_parameters`."""
        return np.concatenate([[a, c - a], self.kernel_parameters(a, c, p)])

    def kernel_parameters(self, a: float, c: float, p: np.ndarray) -> np.ndarray:
        """The ``p`` of the kernels on the segment ``[a, c]``: the model's parameters
        and, for a law with a segment form, that segment's polynomials."""
        if self.segments is None:
            return np.asarray(p, float)
        return np.concatenate([p, self.segments.parameters(a, c)])

    def segment_jacobian(self) -> ca.Function:
        """``Function(x0, par) -> (xf, dxf/dx0)`` over one segment (CVODES forward
        sensitivities; ``par`` of :meth:`segment_parameters`)."""
        if self._jac is None:
            # symbolic: exact AD sensitivities
            if self.segments is None:
                exact = self.system.kernels(compiled=False).dae
            else:
                exact = segment_kernels(self.system, self.segments, compiled=False).dae
            F1 = ca.integrator("flight_segment_end", "cvodes", exact, 0.0, 1.0, self._opts)
            x0 = ca.MX.sym("x0", self.system.n_states)
            par = ca.MX.sym("par", F1.size1_in("p"))
            xf = F1(x0=x0, p=par)["xf"]
            self._jac = ca.Function("segment_jacobian", [x0, par], [xf, ca.jacobian(xf, x0)])
        return self._jac

    def monodromy(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        tau0: float,
        tau1: float,
        restart: Callable[[float], np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``x(tau1)`` and ``dx(tau1)/dx(tau0)``: the product of the segments' Jacobians,
        each from CVODES forward sensitivities started at the identity (so a strongly
        unstable orbit does not make one long sensitivity integration grow without bound).

        Parameters
        ----------
        x0, p, tau0, tau1
            Initial state, parameters, time span.
        restart
            If given, ``restart(tau)`` is the state each segment starts from (e.g. the
            orbit's node) instead of the end of the previous segment: the Jacobians are
            then taken along that reference rather than along the flown trajectory.

        Raises
        ------
        SimulationError
            If the integrator fails.
        """
        sysm = self.system
        p = np.asarray(p, float)
        b = [tau0, *sysm.law.breakpoints(sysm.model, p, tau0, tau1), tau1]
        J = self.segment_jacobian()
        x = np.asarray(x0, float).ravel()
        M = np.eye(x.size)
        for a, c in zip(b[:-1], b[1:], strict=True):
            if restart is not None:
                x = np.asarray(restart(a), float).ravel()
            try:
                xf, Mk = J(x, self.segment_parameters(a, c, p))
            except RuntimeError as exc:
                raise SimulationError(f"cvodes failed after tau = {a:g}: {failure_text(exc)}") from None
            x = np.asarray(xf).ravel()
            M = np.asarray(Mk) @ M
        return x, M

    def __call__(self, x0: np.ndarray, p: np.ndarray, tau0: float, tau1: float) -> Flight:
        """Fly from ``x(tau0) = x0`` to ``tau1``; stops early (keeping what was
        computed) on an integrator failure, a non-finite state or ground contact."""
        sysm, o = self.system, self.options
        p = np.asarray(p, float)
        b = [tau0, *sysm.law.breakpoints(sysm.model, p, tau0, tau1), tau1]
        x = np.asarray(x0, float).ravel()
        taus, X, bx = [tau0], [x], [x]
        status, message = "completed", f"flown from tau = {tau0:g} to {tau1:g}"
        check_ground = o.stop_on_ground and self.kernels.altitude is not None
        t_start = time.perf_counter()
        reached = [tau0]
        pieces = [(a, c, self.kernel_parameters(a, c, p)) for a, c in zip(b[:-1], b[1:], strict=True)]
        for a, c, kp in pieces:
            try:
                xf = self._F(x0=x, p=np.concatenate([[a, c - a], kp]))["xf"]
                xs = xf.reshape(o.samples, -1)
            except RuntimeError as exc:
                message = f"cvodes failed after tau = {a:g}: {failure_text(exc)}"
                status = "integrator_failure"
                break
            if not np.all(np.isfinite(xs)):
                status, message = "non_finite", f"state became non-finite after tau = {a:g}"
                break
            tt = a + (c - a) * np.arange(1, o.samples + 1) / o.samples
            if check_ground:
                h = self.kernels.altitudes(np.array([c]), xs[-1:], kp)[0]
                if h <= 0:
                    taus.extend(tt)
                    X.extend(xs)
                    status, message = "ground_contact", f"altitude <= 0 at tau = {c:g}"
                    break
            taus.extend(tt)
            X.extend(xs)
            x = xs[-1]
            bx.append(x)
            reached.append(c)
        wall = time.perf_counter() - t_start
        taus_a, X_a = np.asarray(taus), np.vstack(X)
        table = None
        if self.segments is not None:
            # signals interval by interval, each with its polynomials (a point on a
            # boundary with the interval that starts there, as the law selects it)
            table = np.empty((len(taus_a), self.kernels.signals.nnz_out(0)))
            keys = self.segments.intervals(taus_a)
            cut = np.flatnonzero(np.any(np.diff(keys, axis=0) != 0, axis=1)) + 1
            for lo, hi in zip(np.r_[0, cut], np.r_[cut, len(taus_a)], strict=True):
                kp = np.concatenate([p, self.segments.interval_parameters(*keys[lo])])
                table[lo:hi] = self.kernels.signal_table(taus_a[lo:hi], X_a[lo:hi], kp)
        traj = trajectory_from_states(
            sysm,
            p,
            taus_a,
            X_a,
            table=table,
            status=status,
            message=message,
            meta={
                "integrator": "cvodes",
                "rtol": o.rtol,
                "atol": o.atol,
                "compiled": self.kernels.compiled,
                "wall_time_s": wall,
            },
            compiled=self.kernels.compiled,
        )
        return Flight(traj, np.asarray(reached), np.vstack(bx), wall)


def segment_kernels(system: System, form: SegmentForm, compiled: bool | None) -> SystemKernels:
    """Kernels of the closed loop of a law in segment form (see
    :class:`~laksa_ocp.ocp.optimal_law.SegmentForm`): their ``p`` is ``[model
    parameters; q]`` with ``q`` the polynomials of one segment. Compiled as
    :meth:`System.kernels` decides; built once per system."""
    want = compilation_enabled() if compiled is None else bool(compiled)
    cache = system.__dict__.setdefault("_segment_kernels", {})
    if want not in cache:
        n_law = len(system.law.state_names)
        cache[want] = build_kernels(system.model, form.expressions, n_law, form.size, want, "segment_law")
    return cache[want]


def relative_deviation(orbit: OptimalOrbit, tau: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``max_i |x_i(tau) - x*_i(tau)| / s_i`` at each time (flown states)."""
    idx, sc = orbit.flown_indices, orbit.state_scales()
    ref = orbit.x.values(tau)[:, idx]
    return np.max(np.abs(np.asarray(X) - ref) / sc, axis=1)


@dataclass
class OpenLoopReport:
    """Open-loop replay of an optimal law.

    Attributes
    ----------
    mismatch_one_period
        Relative mismatch ``max_i |x_i(T) - x*_i(T)| / s_i`` after one period from the
        optimal initial state (``inf`` if the flight stopped earlier).
    node_mismatch
        The same at every interval boundary reached (first entry 0).
    node_tau
        Those boundaries (tau).
    growth_per_period
        Fitted growth factor of the deviation per period, ``exp(lambda T)``, from a
        least-squares line through ``log(deviation)`` where the deviation is in the
        linear range ``[fit_range]``; ``nan`` if fewer than 3 points are in range.
    fit_range
        The deviation window used for the fit.
    fit_points
        Number of boundaries in the window.
    floquet
        Multipliers of the open-loop orbit (if computed).
    flight
        The flight itself.
    """

    mismatch_one_period: float
    node_mismatch: np.ndarray
    node_tau: np.ndarray
    growth_per_period: float
    fit_range: tuple[float, float]
    fit_points: int
    floquet: Floquet | None
    flight: Flight

    def summary(self) -> str:
        mu = "n/a" if self.floquet is None else f"{np.max(np.abs(self.floquet.multipliers)):.4g}"
        return "\n".join(
            [
                f"open loop: relative mismatch after one period {self.mismatch_one_period:.3e}",
                f"  fitted growth of the deviation per period {self.growth_per_period:.4g} "
                f"({self.fit_points} boundaries with deviation in "
                f"[{self.fit_range[0]:g}, {self.fit_range[1]:g}]); "
                f"largest |Floquet multiplier| {mu}",
                f"  flight: {self.flight.trajectory.status} ({self.flight.trajectory.message})",
            ]
        )


@fill
def open_loop_report(
    orbit: OptimalOrbit,
    periods: int = 3,
    *,
    options: FlightOptions | None = None,
    fit_range: tuple[float, float] = (1e-3, 1e-1),
    floquet: bool = True,
) -> OpenLoopReport:
    """Replay the optimal decisions open loop for ``periods`` periods.

    Parameters
    ----------
    orbit
        The optimal orbit.
    periods
        Periods flown (the flight stops early on ground contact or failure).
    %(integration_options)s
    fit_range
        Deviations (relative) counted as the linear range for the growth fit: above the
        discretisation error, below the nonlinear saturation.
    floquet
        Also compute the open-loop Floquet multipliers at the optimal initial state.
    """
    law = OptimalControlLaw(orbit)
    system = System(orbit.model, law)
    flight = Flyer(system, options)(orbit.x0(), orbit.p, 0.0, periods * orbit.period)
    tau, Xb = flight.boundaries, flight.boundary_states
    dev = relative_deviation(orbit, tau, Xb)
    T = orbit.period
    one = np.isclose(tau, T, rtol=0, atol=1e-9 * T)
    mismatch = float(dev[one][0]) if one.any() else float("inf")
    lo, hi = fit_range
    sel = (dev >= lo) & (dev <= hi)
    growth = float("nan")
    if sel.sum() >= 3:
        slope = np.polyfit(tau[sel], np.log(dev[sel]), 1)[0]
        growth = float(np.exp(slope * T))
    fl = orbit_multipliers(law, options=options) if floquet else None
    return OpenLoopReport(mismatch, dev, tau, growth, fit_range, int(sel.sum()), fl, flight)


def orbit_multipliers(
    law: OptimalControlLaw, *, model: Model | None = None, options: FlightOptions | None = None
) -> Floquet:
    """Floquet multipliers of the law's orbit flown on ``model`` (default the orbit's).

    The monodromy is the product of the interval Jacobians from CVODES sensitivities
    (:meth:`Flyer.monodromy`), each interval started from its collocation node
    ``x*(t_k)``: the linearisation is taken along the optimal orbit (to its
    discretisation error) even where the orbit is unstable and a single flight drifts
    off it within a period. The multipliers are its eigenvalues
    (:func:`laksa_ocp.periodic.floquet_from_monodromy`). The law is periodic in time, so
    the flown system is non-autonomous: no multiplier is trivial and stability means
    every ``|mu| < 1``.
    """
    o = law.orbit
    flyer = Flyer(System(model or o.model, law), options)
    idx = o.flown_indices
    _, M = flyer.monodromy(o.x0(), o.p, 0.0, o.period, restart=lambda tau: o.x(tau)[idx])
    return floquet_from_monodromy(M, o.period, autonomous=False)


def plant_model(model: Model, wind: str | None = None) -> Model:
    """``model`` rebuilt with another wind model (``None``: unchanged)."""
    if wind is None or model.options.get("wind") == wind:
        return model
    if "wind" not in model.options:
        raise ValueError(f"model '{model.name}' has no wind option")
    # only the build options: a model may record what they imply too (KiteElastic: its
    # topology), which its builder does not take
    accepted = {f.name for f in fields(MODELS[model.name][1])}
    options = {k: v for k, v in model.options.items() if k in accepted}
    return build_model(model.name, **{**options, "wind": wind})


@dataclass(frozen=True)
class PlantSpec:
    """The plant an optimal law or a controller is flown on: the orbit's model and
    parameters, perturbed, flown from a start state to an end time.

    :func:`tracking_run` and :func:`~laksa_ocp.ocp.mpc_flight.mpc_run` take one as
    ``plant=`` or its fields as keywords.

    Attributes
    ----------
    wind
        Plant wind model (e.g. ``"shear_gust"``, LAKSA wind type 1); default the model's.
    parameters
        Plant parameter values by name (SI), replacing the orbit's.
    parameter_factors
        Plant parameters multiplied by a factor, e.g. ``{"aero.Cnbeta": 1.1}``.
    options
        Plant integration settings; default those of the flight.
    x0
        Initial flown state; default the orbit's at ``tau = 0``.
    end
        End time (tau), overriding the number of periods.
    """

    wind: str | None = None
    parameters: Mapping[str, float] | None = None
    parameter_factors: Mapping[str, float] | None = None
    options: FlightOptions | None = None
    x0: np.ndarray | None = None
    end: float | None = None

    def model(self, orbit: OptimalOrbit) -> Model:
        """The orbit's model with the plant's wind."""
        return plant_model(orbit.model, self.wind)

    def parameter_vector(self, orbit: OptimalOrbit) -> np.ndarray:
        """The orbit's parameter vector with the plant's values replaced (SI), then scaled."""
        names = orbit.model.parameter_names
        p = np.array(orbit.p, float)
        for table, scale in ((self.parameters or {}, False), (self.parameter_factors or {}, True)):
            for k, v in table.items():
                if k not in names:
                    raise KeyError(f"model '{orbit.model.name}' has no parameter '{k}'")
                p[names.index(k)] = p[names.index(k)] * float(v) if scale else float(v)
        return p

    def start(self, orbit: OptimalOrbit) -> np.ndarray:
        """Initial flown state."""
        return orbit.x0() if self.x0 is None else np.asarray(self.x0, float).ravel()

    def end_time(self, orbit: OptimalOrbit, periods: float) -> float:
        """End time (tau): :attr:`end`, else ``periods`` periods of the orbit."""
        return periods * orbit.period if self.end is None else float(self.end)

    def perturbation(self, model: Model, feedback: Any) -> dict[str, Any]:
        """What differs from the nominal flight, for reports (``model``: the plant's)."""
        return {
            "wind": model.options.get("wind"),
            **dict(self.parameters or {}),
            **{f"{k} x": f for k, f in (self.parameter_factors or {}).items()},
            "feedback": feedback,
        }


def plant_spec(plant: PlantSpec | None, keywords: Mapping[str, Any]) -> PlantSpec:
    """``plant`` (default :class:`PlantSpec`'s defaults) with the fields given as
    ``keywords`` replaced (an unknown one raises ``TypeError``)."""
    return build_options(PlantSpec, plant, keywords)


def mean_objective(term: Term | None, traj: Trajectory, tau0: float = -np.inf) -> float:
    """Time average of a ``mean_output`` objective term over ``traj`` from ``tau0``
    (trapezoidal rule, SI); ``nan`` for other terms."""
    if term is None or term.kind != "mean_output":
        return float("nan")
    opts = term.options
    sig = np.asarray(traj[opts["output"]], float)
    if "projection" in opts:
        sig = sig @ np.asarray(opts["projection"], float)
    elif "component" in opts:
        sig = sig[:, int(opts["component"])]
    sel = traj.tau >= tau0 - 1e-12
    t = traj.tau[sel]
    return float(np.trapezoid(sig[sel], t) / (t[-1] - t[0]))


@dataclass
class TrackingErrors:
    """How closely a closed-loop flight followed its optimal orbit, from the second period
    on (the transient from the optimal initial state into the plant's orbit left out); a
    flight shorter than two periods is taken whole (a cycle average over part of a cycle
    would mean nothing).

    Attributes
    ----------
    rms_error
        RMS over time of the relative deviation ``|x_i - x*_i| / s_i``, all flown states
        pooled, over that window.
    max_error
        Its maximum over the same window.
    rms_by_state
        RMS deviation of each flown state in SI over that window.
    mean_objective
        Time average of the orbit's first objective term over the window (SI).
    ocp_objective
        The optimum's value of that term.
    periods
        Periods flown (completed).
    """

    rms_error: float
    max_error: float
    rms_by_state: dict[str, float]
    mean_objective: float
    ocp_objective: float
    periods: float


def tracking_errors(orbit: OptimalOrbit, traj: Trajectory) -> dict[str, Any]:
    """The :class:`TrackingErrors` fields of the flight ``traj`` against ``orbit`` (the
    flown states first in ``traj.y``, other states after them)."""
    T = orbit.period
    window = traj.tau >= (T if traj.tau[-1] >= 2 * T - 1e-9 else traj.tau[0])
    tau = traj.tau[window]
    n_flown = len(orbit.flown_indices)
    dev = (traj.y[window, :n_flown] - orbit.x.values(tau)[:, orbit.flown_indices]) / orbit.state_scales()
    rms_state = np.sqrt(np.mean((dev * orbit.state_scales() * orbit.si_factors()) ** 2, axis=0))
    return {
        "rms_error": float(np.sqrt(np.mean(dev**2))),
        "max_error": float(np.max(np.abs(dev))),
        "rms_by_state": dict(zip(orbit.flown_names, rms_state.tolist(), strict=True)),
        "mean_objective": mean_objective(orbit.objective_term, traj, float(tau[0])),
        "ocp_objective": orbit.objective,
        "periods": float(traj.tau[-1] / T),
    }


@dataclass
class TrackingReport(TrackingErrors):
    """A closed-loop run on a (perturbed) plant: the :class:`TrackingErrors` of its
    flight, and

    Attributes
    ----------
    flight
        The flight.
    perturbation
        What was changed in the plant.
    """

    flight: Flight
    perturbation: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        tr = self.flight.trajectory
        worst = sorted(self.rms_by_state.items(), key=lambda kv: -abs(kv[1]))[:4]
        return "\n".join(
            [
                f"tracking run ({self.perturbation}): {tr.status} after {self.periods:.3g} periods",
                f"  relative deviation from x*(tau): RMS {self.rms_error:.3e}, max {self.max_error:.3e}",
                "  largest RMS deviations (SI): " + ", ".join(f"{k} {v:.3g}" for k, v in worst),
                f"  mean objective {self.mean_objective:.6g} vs OCP {self.ocp_objective:.6g} "
                f"({100 * (self.mean_objective / self.ocp_objective - 1):+.2f} %)",
                f"  real-time factor {self.flight.real_time_factor:.1f}",
            ]
        )


def tracking_run(
    law: OptimalControlLaw,
    periods: int = 10,
    *,
    plant: PlantSpec | None = None,
    **plant_keywords: Any,
) -> TrackingReport:
    """Fly ``law`` for ``periods`` periods on a perturbed plant.

    Parameters
    ----------
    law
        The optimal law (with or without feedback); its controller keeps the nominal model.
    periods
        Periods to fly (the plant's ``end`` overrides).
    plant
        The plant (:class:`PlantSpec`: wind, parameters, integration settings, start,
        end); default the nominal one.
    **plant_keywords
        Fields of :class:`PlantSpec` (``wind``, ``parameters``, ``parameter_factors``,
        ``options``, ``x0``, ``end``), replacing those of ``plant``.

    Notes
    -----
    The error statistics and the mean objective are taken from the second period on, so
    the transient from the optimal initial state into the perturbed plant's orbit is
    left out; a flight shorter than two periods is taken whole (a cycle average over
    part of a cycle would mean nothing).
    """
    o = law.orbit
    plant = plant_spec(plant, plant_keywords)
    model = plant.model(o)
    p = plant.parameter_vector(o)
    system = System(model, law)
    flight = Flyer(system, plant.options)(plant.start(o), p, 0.0, plant.end_time(o, periods))
    return TrackingReport(
        **tracking_errors(o, flight.trajectory),
        flight=flight,
        perturbation=plant.perturbation(model, law.feedback),
    )
