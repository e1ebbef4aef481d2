"""Closed-loop flights of the tracking NMPC on a plant that may differ from its model.

The plant is the model (another wind model, other parameters if asked) closed by
:class:`HeldDecisions`: the chain states of the optimised controls and the decisions,
held constant over each sample, are law states. At every sampling instant the
controller reads the flown state ``[y; z_free]``, the decisions it returns replace the
held ones, and CVODES integrates the plant over the sample. The flight stops, keeping
what it flew, on an integrator failure, a non-finite state or ground contact; a failed
QP does not stop it (the controller's fallback is applied and reported per step).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..interrupts import failure_text
from ..laws.base import ControlLaw, LawContext, LawExpressions
from ..model import Model
from ..results import Trajectory
from ..simulate import trajectory_from_states
from ..system import System
from .flight import FlightOptions, PlantSpec, TrackingErrors, plant_spec, tracking_errors
from .mpc import MpcStep, TrackingMpc
from .mpc_model import ConstraintSet, orbit_output
from .reference import OptimalOrbit


@dataclass(frozen=True, eq=False)
class HeldDecisions(ControlLaw):
    """Plant side of a sampled controller: the chain states of the optimised controls
    and the free decisions are the law's states, the decisions with zero derivative
    (held between samples; the controller overwrites them at each sample)."""

    orbit: OptimalOrbit

    @property
    def chain_names(self) -> list[str]:
        names = self.orbit.chains.state_names
        return [names[i] for i in self.orbit.free_chain_states]

    @property
    def decision_names(self) -> list[str]:
        names = self.orbit.chains.decision_names
        return [names[i] for i in self.orbit.free_decisions]

    @property
    def state_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self.chain_names + self.decision_names)

    def state_quantities(self, model: Model) -> list[str]:
        return [self.orbit.chains.quantity(n) for n in self.state_names]

    def build(self, ctx: LawContext) -> LawExpressions:
        o = self.orbit
        if ctx.model.control_names != o.model.control_names:
            raise ValueError(
                f"plant controls {ctx.model.control_names} differ from the orbit's {o.model.control_names}"
            )
        nzf = len(o.free_chain_states)
        z_const = np.asarray(o.nodes.X[0, o.ny :, 0], float)
        v_const = np.asarray(o.nodes.V[0], float)
        zf = {i: ctx.z[j] for j, i in enumerate(o.free_chain_states)}
        vf = {i: ctx.z[nzf + j] for j, i in enumerate(o.free_decisions)}
        z = ca.vertcat(*[zf.get(i, ca.SX(float(z_const[i]))) for i in range(len(z_const))])
        v = ca.vertcat(*[vf.get(i, ca.SX(float(v_const[i]))) for i in range(len(v_const))])
        u = o.chains.controls(z if z.numel() else ca.SX(0, 1), v)
        zdot_all = o.chains.derivatives(z, v)
        zdot = [zdot_all[i] for i in o.free_chain_states] + [ca.SX(0.0)] * len(o.free_decisions)
        return LawExpressions(u=u, zdot=ca.vertcat(*zdot) if zdot else ca.SX(0, 1))


@dataclass
class ConstraintViolation:
    """Largest violation of one bound along a flight.

    Attributes
    ----------
    label
        ``name[component]`` and the bounds (SI).
    worst
        Largest violation (SI, 0 when the bound holds everywhere).
    relative
        ``worst`` over the bound's scale (its largest magnitude along the orbit, or the
        bound's own magnitude).
    tau
        Where it occurred (tau).
    """

    label: str
    worst: float
    relative: float
    tau: float


@dataclass
class MpcReport(TrackingErrors):
    """A closed-loop NMPC flight: the :class:`~laksa_ocp.ocp.flight.TrackingErrors` of
    its trajectory, and

    Attributes
    ----------
    trajectory
        The plant's trajectory (SI signals; the held decisions are signals too).
    steps
        What the controller did at every sampling instant.
    wall_s, cpu_s
        Wall and process CPU time of the whole closed loop (plant and controller) [s].
    violations
        Worst violation of every declared bound and of the decision limits.
    perturbation
        What differs in the plant.
    """

    trajectory: Trajectory
    steps: list[MpcStep]
    wall_s: float
    cpu_s: float
    sample_time: float
    violations: list[ConstraintViolation] = field(default_factory=list)
    perturbation: dict[str, Any] = field(default_factory=dict)

    @property
    def solve_wall_s(self) -> np.ndarray:
        return np.array([s.wall_s for s in self.steps])

    @property
    def solve_cpu_s(self) -> np.ndarray:
        return np.array([s.cpu_s for s in self.steps])

    @property
    def failed_steps(self) -> list[MpcStep]:
        """Steps whose QP failed (a fallback was applied)."""
        return [s for s in self.steps if not s.ok]

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second of the closed loop."""
        t = self.trajectory.t
        return float(t[-1] - t[0]) / max(self.wall_s, 1e-12)

    @property
    def real_time_factor_cpu(self) -> float:
        """Simulated seconds per CPU second of the closed loop."""
        t = self.trajectory.t
        return float(t[-1] - t[0]) / max(self.cpu_s, 1e-12)

    @property
    def worst_violation(self) -> ConstraintViolation | None:
        return max(self.violations, key=lambda v: v.relative) if self.violations else None

    def summary(self) -> str:
        tr = self.trajectory
        w, c = self.solve_wall_s, self.solve_cpu_s
        worst = self.worst_violation
        viol = (
            "none"
            if worst is None or worst.worst == 0
            else (
                f"{worst.label}: {worst.worst:.3g} SI ({100 * worst.relative:.2f} % of its scale) at "
                f"t = {worst.tau * tr.time_scale:.2f} s"
            )
        )
        failed = self.failed_steps
        ts = self.sample_time
        return "\n".join(
            [
                f"NMPC flight ({self.perturbation}): {tr.status} after {self.periods:.3g} periods, "
                f"{len(self.steps)} steps of {ts:.3g} s",
                f"  relative deviation from x*(tau): RMS {self.rms_error:.3e}, max {self.max_error:.3e}",
                f"  mean objective {self.mean_objective:.6g} vs OCP {self.ocp_objective:.6g} "
                f"({100 * (self.mean_objective / self.ocp_objective - 1):+.2f} %)",
                f"  worst constraint violation: {viol}",
                f"  per-step solve: mean {1e3 * np.mean(c):.2f} ms CPU ({1e3 * np.mean(w):.2f} ms wall), "
                f"max {1e3 * np.max(c):.2f} ms CPU ({1e3 * np.max(w):.2f} ms wall); "
                f"{100 * np.mean(c) / ts:.1f} % / {100 * np.max(c) / ts:.1f} % of ts (CPU)",
                f"  failed steps: {len(failed)}"
                + (
                    f" (first at tau = {failed[0].tau:.4g}: {failed[0].status}, {failed[0].fallback})"
                    if failed
                    else ""
                ),
                f"  real-time factor {self.real_time_factor:.1f} (wall), "
                f"{self.real_time_factor_cpu:.1f} (CPU)",
            ]
        )


def plant_parameters(
    orbit: OptimalOrbit,
    parameters: Mapping[str, float] | None = None,
    parameter_factors: Mapping[str, float] | None = None,
) -> np.ndarray:
    """The orbit's parameter vector with values replaced (SI) or scaled by name
    (:meth:`PlantSpec.parameter_vector <laksa_ocp.ocp.flight.PlantSpec.parameter_vector>`)."""
    return PlantSpec(parameters=parameters, parameter_factors=parameter_factors).parameter_vector(orbit)


def _altitude_function(system: System) -> ca.Function | None:
    m = system.model
    if "altitude" not in m.output_names:
        return None
    tau, x, p = ca.SX.sym("tau"), ca.SX.sym("x", system.n_states), ca.SX.sym("p", m.n_parameters)
    y, z = x[: m.n_states], x[m.n_states :]
    u = system.law.build(LawContext(m, tau, y, z, p)).u
    outs = m.output_function(tau, y, u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    return ca.Function("altitude", [tau, x, p], [outs[m.output_names.index("altitude")]])


def mpc_run(
    controller: TrackingMpc,
    periods: float = 10,
    *,
    bounds: Sequence[Any] | None = None,
    plant: PlantSpec | None = None,
    **plant_keywords: Any,
) -> MpcReport:
    """Fly ``controller`` on a (perturbed) plant for ``periods`` periods.

    Parameters
    ----------
    controller
        The NMPC; it keeps its nominal model whatever the plant.
    periods
        Periods to fly (the plant's ``end`` overrides).
    plant
        The plant (:class:`~laksa_ocp.ocp.flight.PlantSpec`: wind, parameters,
        integration settings, start, end); default the nominal one, integrated with
        ``rtol = 1e-8``, ``atol = 1e-10`` (``samples``: output points per sample).
    **plant_keywords
        Fields of the plant (``wind``, ``parameters``, ``parameter_factors``,
        ``options``, ``x0``, ``end``), replacing those of ``plant``.
    bounds
        Bounds whose violation is measured along the flight (SI); default the
        controller's own (declared bounds and decision limits).
    """
    orbit = controller.orbit
    plant = plant_spec(plant, plant_keywords)
    o = plant.options or FlightOptions(rtol=1e-8, atol=1e-10)
    model = plant.model(orbit)
    p = plant.parameter_vector(orbit)
    law = HeldDecisions(orbit)
    system = System(model, law)
    n_flown = len(orbit.flown_indices)
    h = controller.h
    tau_end = plant.end_time(orbit, periods)
    n_steps = max(1, int(np.ceil(tau_end / h - 1e-9)))
    x_s, s = ca.SX.sym("x", system.n_states), ca.SX.sym("s")
    start, pp = ca.SX.sym("start"), ca.SX.sym("p", model.n_parameters)
    dae = {"x": x_s, "t": s, "p": ca.vertcat(start, pp), "ode": h * system.rhs(start + h * s, x_s, pp)}
    grid = list(np.arange(1, o.samples + 1) / o.samples)
    F = ca.integrator(
        "plant_sample",
        "cvodes",
        dae,
        0.0,
        grid,
        {"abstol": o.atol, "reltol": o.rtol, "max_num_steps": o.max_steps, "linear_solver": "csparse"},
    )
    altitude = _altitude_function(system) if o.stop_on_ground else None
    x = np.concatenate([plant.start(orbit), orbit.nodes.V[0, orbit.free_decisions]])
    taus, X, steps = [0.0], [x.copy()], []
    status, message = "completed", f"flown to tau = {tau_end:g}"
    controller.reset()
    controller.prepare(0.0, x[:n_flown])  # start-up, before the clock runs
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(n_steps):
        tau = k * h
        step = controller.step(tau, x[:n_flown])
        steps.append(step)
        x[n_flown:] = step.decision
        X[-1] = x.copy()  # the decision applied from this instant on
        try:
            xs = np.asarray(F(x0=x, p=np.concatenate([[tau], p]))["xf"]).T
        except RuntimeError as exc:
            status, message = "integrator_failure", f"cvodes failed after tau = {tau:g}: {failure_text(exc)}"
            break
        if not np.all(np.isfinite(xs)):
            status, message = "non_finite", f"state became non-finite after tau = {tau:g}"
            break
        taus.extend(tau + h * np.asarray(grid))
        X.extend(xs)
        x = xs[-1].copy()
        if altitude is not None and float(altitude(tau + h, x, p)) <= 0:
            status, message = "ground_contact", f"altitude <= 0 at tau = {tau + h:g}"
            break
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    traj = trajectory_from_states(
        system,
        p,
        np.asarray(taus),
        np.vstack(X),
        status=status,
        message=message,
        meta={"integrator": "cvodes", "rtol": o.rtol, "atol": o.atol, "wall_time_s": wall, "feedback": "mpc"},
    )
    return _report(controller, traj, steps, wall, cpu, model, plant, bounds)


def _report(controller, traj, steps, wall, cpu, model, plant, bounds) -> MpcReport:
    orbit = controller.orbit
    return MpcReport(
        **tracking_errors(orbit, traj),
        trajectory=traj,
        steps=steps,
        wall_s=wall,
        cpu_s=cpu,
        sample_time=controller.sample_time,
        violations=flight_violations(
            orbit, traj, controller.bounds if bounds is None else bounds, controller.constraints
        ),
        perturbation=plant.perturbation(model, "mpc"),
    )


def flight_violations(
    orbit: OptimalOrbit,
    traj: Trajectory,
    bounds: Sequence[Any] = (),
    constraints: ConstraintSet | None = None,
) -> list[ConstraintViolation]:
    """Worst violation along ``traj`` of each bound and of the decision bounds a
    controller enforced (``constraints``, limits included; skipped when ``None`` or
    when the trajectory does not carry the decisions).

    Bounds are checked at every output sample of the trajectory (SI signals); a bound
    on a signal the trajectory lacks is skipped.
    """
    out: list[ConstraintViolation] = []
    for b in bounds:
        if b.name not in traj:
            continue
        comp = getattr(b, "component", None)
        sig = np.asarray(traj[b.name], float)
        sig = sig if comp is None else sig[:, comp]
        label = f"{b.name}{'' if comp is None else f'[{comp}]'}"
        out.append(_violation(traj, label, sig, b.lower, b.upper, _bound_scale(orbit, b)))
    if constraints is None:
        return out
    names = [orbit.chains.decision_names[i] for i in orbit.free_decisions]
    for j, name in enumerate(names):
        if name not in traj:
            continue
        si = orbit.model.si_factor(orbit.chains.quantity(name), orbit.p)
        lo, hi = constraints.decision_lower[j] * si, constraints.decision_upper[j] * si
        scale = max(abs(lo) if np.isfinite(lo) else 0.0, abs(hi) if np.isfinite(hi) else 0.0, 1e-12)
        sig = np.asarray(traj[name], float)
        out.append(_violation(traj, f"{name} (enforced limits)", sig, lo, hi, scale))
    return out


def _bound_scale(orbit: OptimalOrbit, b: Any) -> float:
    """The larger of the bound's magnitude and the signal's along the orbit (outputs)."""
    finite = [abs(v) for v in (b.lower, b.upper) if np.isfinite(v)]
    peak = 0.0
    if b.name in orbit.model.output_names:
        peak = float(np.max(np.abs(orbit_output(orbit, b.name, getattr(b, "component", None)))))
    return float(max(max(finite, default=0.0), peak, 1e-12))


def _violation(
    traj: Trajectory, name: str, sig: np.ndarray, lo: float, hi: float, scale: float
) -> ConstraintViolation:
    over = np.maximum(np.maximum(lo - sig, sig - hi), 0.0)
    i = int(np.argmax(over)) if over.size else 0
    label = f"{name} in [{lo:.4g}, {hi:.4g}]"
    worst = float(over[i]) if over.size else 0.0
    return ConstraintViolation(label, worst, worst / scale, float(traj.tau[i]) if over.size else 0.0)
