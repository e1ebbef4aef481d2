"""Tracking NMPC against clipped TV-LQR on an optimal orbit, nominal and perturbed.

For one bundled optimal-control problem (default ``kite_surf/optimal_steering``) the
OCP is solved (or read with ``--folder``) and flown for ``--periods`` periods:

* NMPC on the nominal plant (no decision limits beyond the declared bounds);
* under LAKSA's gusty sheared wind (``shear_gust``) with a 10 % larger lift slope
  (``aero.Czalpha`` x 1.1) on the plant only, with every decision limited to ``F``
  times its optimal peak for each ``F`` of ``--limits``: NMPC (the limits are
  constraints) and TV-LQR whose decisions are clipped to them.

With ``--replan`` the disturbance is first measured along the orbit (the shear factor
of the wind at the vehicle, the gust against the cycle) and the orbit re-planned in the
plant's measured wind profile (the shear, no gust; the lift-slope error unknown to the
controller, :mod:`laksa_ocp.ocp.mpc_replan`); its peak decisions are printed in units of
the nominal peaks, and NMPC and clipped TV-LQR tracking the re-planned orbit are flown on
the same perturbed plant with the same limits (the nominal peaks times ``F``); their
objective is given against the re-planned optimum and against the nominal one.

The table gives periods completed, RMS relative deviation from the orbit, the mean of
the OCP's objective term against the optimum, the worst constraint violation (relative
to the bound's scale), the per-step solve time of the NMPC (process CPU, mean and max,
and as a share of the sample time), failed QP steps and the real-time factor of the
whole closed loop (plant and controller, CPU) and the largest decision applied, in
units of its optimal peak. ``--solvers`` first times the QP solvers of the CasADi
wheel on a short nominal flight; ``--no-nominal`` leaves out the nominal rows.

Run: ``python bench/bench_mpc.py [--problem P] [--folder F] [--periods M]
[--horizon N] [--ts S] [--limits 1.5,10] [--solvers] [--no-nominal] [--replan]
[--reference-height H] [--refine R] [--save DIR] [--replanned DIR]
[--disturbance-gain A]``: ``--save DIR``
writes the solutions to ``DIR/nominal`` and ``DIR/replanned``, which a later run reads
with ``--folder DIR/nominal --replan --replanned DIR/replanned``. Times are CPU seconds of this process; on a
shared machine wall times are longer.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import laksa_ocp as lk
from laksa_ocp.ocp import load_solution
from laksa_ocp.ocp.flight import FlightOptions, tracking_run
from laksa_ocp.ocp.mpc import QP_SOLVERS, MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import flight_violations, mpc_run
from laksa_ocp.ocp.mpc_foresight import peak_limits
from laksa_ocp.ocp.mpc_replan import (
    GUST,
    SHEAR,
    peak_ratios,
    replan_in_shear,
    shear_problem,
    wind_along_orbit,
)
from laksa_ocp.ocp.optimal_law import OptimalControlLaw
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.tvlqr import LqrOptions, periodic_lqr

DISTURBANCE = {"wind": "shear_gust", "parameter_factors": {"aero.Czalpha": 1.1}}
#: plant tolerances: the tracking figures change by far less than their last digit
PLANT = FlightOptions(rtol=1e-7, atol=1e-9)


def peak_used(orbit, traj) -> str:
    """Largest applied decision along the flight, in units of its peak on ``orbit``."""
    ratios = []
    for j in orbit.free_decisions:
        name = orbit.chains.decision_names[j]
        if name not in traj:
            continue
        si = orbit.model.si_factor(orbit.chains.quantity(name), orbit.p)
        peak = np.max(np.abs(orbit.nodes.V[:, j])) * abs(si)
        ratios.append(np.max(np.abs(np.asarray(traj[name], float))) / peak)
    return f"{max(ratios):.2f}x" if ratios else "-"


def worst(violations) -> str:
    if not violations:
        return "-"
    w = max(violations, key=lambda v: v.relative)
    return "none" if w.worst == 0 else f"{100 * w.relative:.2g} % {w.label.split(' ')[0]}"[:28]


COLUMNS = (
    ("control", 7),
    ("plant", 9),
    ("limit", 10),
    ("periods", 7),
    ("RMS dev", 8),
    ("obj vs OCP", 10),
    ("worst violation", 28),
    ("solve ms CPU mean/max (% of ts)", 32),
    ("failed", 6),
    ("RTF CPU", 7),
    ("peak used", 9),
)


def row(*cells: str) -> str:
    cells = cells + ("-",) * (len(COLUMNS) - len(cells))
    return " ".join(f"{c:>{w}s}" for c, (_, w) in zip(cells, COLUMNS, strict=True))


def header() -> str:
    return row(*(name for name, _ in COLUMNS))


def relative(obj: float, ocp: float) -> str:
    return f"{100 * (obj / ocp - 1):+.1f} %" if np.isfinite(obj) and np.isfinite(ocp) else "-"


def mpc_row(orbit, options, bounds, factor, periods, plant_kw, nominal=None, label="NMPC") -> str:
    """One NMPC flight; ``nominal``: the orbit whose peaks set the limits (default
    ``orbit``), against whose optimum the objective is also given."""
    ref = nominal or orbit
    limits = None if factor is None else peak_limits(ref, factor)
    ctrl = TrackingMpc(orbit, options, bounds, limits)
    rep = mpc_run(ctrl, periods, options=PLANT, **plant_kw)
    c = rep.solve_cpu_s
    ts = rep.sample_time
    solve = f"{1e3 * c.mean():.1f}/{1e3 * c.max():.1f} ({100 * c.mean() / ts:.1f}/{100 * c.max() / ts:.1f})"
    cells = (worst(rep.violations), solve, str(len(rep.failed_steps)), f"{rep.real_time_factor_cpu:.1f}")
    limit = "-" if factor is None else f"{factor:g}x"
    return flight_row(label, plant_kw, limit, rep, rep.trajectory, cells, orbit, ref)


def lqr_row(orbit, gains, bounds, factor, periods, plant_kw, nominal=None, label="TV-LQR") -> str:
    ref = nominal or orbit
    law = OptimalControlLaw(orbit, gains, None if factor is None else peak_limits(ref, factor))
    c0 = time.process_time()
    rep = tracking_run(law, periods=periods, options=PLANT, **plant_kw)
    cpu = time.process_time() - c0
    tr = rep.flight.trajectory
    cells = (worst(flight_violations(orbit, tr, bounds)), "-", "-", f"{(tr.t[-1] - tr.t[0]) / cpu:.1f}")
    limit = "-" if factor is None else f"{factor:g}x clip"
    return flight_row(label, plant_kw, limit, rep, tr, cells, orbit, ref)


def flight_row(label, plant_kw, limit, rep, trajectory, cells, orbit, nominal) -> str:
    """The table row of a tracking flight: ``cells`` are the controller's own columns
    (violations, solve times, failed steps, real-time factor), ``nominal`` the orbit
    whose peaks set the limits."""
    return (
        row(
            label,
            "perturbed" if plant_kw else "nominal",
            limit,
            f"{rep.periods:.2f}",
            f"{rep.rms_error:.3f}",
            relative(rep.mean_objective, rep.ocp_objective),
            *cells,
            peak_used(nominal, trajectory),
        ).rstrip()
        + versus(rep.mean_objective, orbit, nominal)
        + ("" if trajectory.completed else f"   ({trajectory.status})")
    )


def versus(obj: float, orbit, nominal) -> str:
    """The objective against the nominal optimum when ``orbit`` is another (re-planned) one."""
    return "" if orbit is nominal else f"   ({relative(obj, nominal.objective)} vs nominal OCP)"


def saved_replan(prob, folder: str, parameters) -> OptimalOrbit:
    """The re-planned orbit of a folder written by ``--save``: the problem in the
    sheared wind at its shear exponent."""
    sheared = shear_problem(prob, parameters)
    exponent = {SHEAR: float(prob.parameters[SHEAR])}
    return OptimalOrbit.from_saved(load_solution(folder), sheared, parameters=exponent)


def time_solvers(orbit, options, bounds, periods: float) -> None:
    print(f"\nQP solvers, nominal plant, {periods:g} period(s):")
    for name in QP_SOLVERS:
        try:
            opts = MpcOptions(**{**options.__dict__, "qp_solver": name})
            ctrl = TrackingMpc(orbit, opts, bounds)
            rep = mpc_run(ctrl, periods, options=PLANT)
        except RuntimeError as exc:
            print(f"  {name:8s} unavailable: {str(exc).strip().splitlines()[-1][:80]}")
            continue
        c = rep.solve_cpu_s
        print(
            f"  {name:8s} solve {1e3 * c.mean():7.2f} ms mean, {1e3 * c.max():7.2f} ms max (CPU); "
            f"failed steps {len(rep.failed_steps)}; RMS deviation {rep.rms_error:.2e}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="kite_surf/optimal_steering")
    ap.add_argument("--folder", default=None, help="solution folder (default: solve now)")
    ap.add_argument("--intervals", type=int, default=None)
    ap.add_argument("--refine", type=int, default=None, help="mesh refinement passes (default the problem's)")
    ap.add_argument("--periods", type=float, default=10)
    ap.add_argument("--horizon", type=int, default=10)
    ap.add_argument("--ts", type=float, default=None, help="sample time [s] (default: period / 64)")
    ap.add_argument("--limits", default="1.5,10", help="decision limits, times the optimal peak")
    ap.add_argument("--solvers", action="store_true", help="also time the QP solvers")
    ap.add_argument("--no-nominal", action="store_true", help="only the perturbed rows")
    ap.add_argument("--replan", action="store_true", help="also track the orbit re-planned in the shear")
    ap.add_argument("--reference-height", type=float, default=None, help="plant's shear reference height [m]")
    ap.add_argument("--disturbance-gain", type=float, default=MpcOptions.disturbance_gain, help="0: off")
    ap.add_argument("--replanned", default=None, help="re-planned solution (--save)")
    ap.add_argument("--save", default=None, help="write the solutions here")
    args = ap.parse_args()
    prob = lk.load_problem(args.problem)
    t0 = time.process_time()
    if args.folder:
        if args.replan and not args.replanned:
            ap.error("--replan with --folder needs --replanned (the re-planned solution folder)")
        orbit = OptimalOrbit.from_saved(load_solution(args.folder), prob)
        print(f"solution read from {args.folder}")
    else:
        sol = prob.solve(intervals=args.intervals, refine=args.refine)
        print(f"OCP solve {time.process_time() - t0:.1f} s CPU: {sol.status}, objective {sol.objective:.6g}")
        orbit = OptimalOrbit.from_solution(sol)
        if args.save:
            print(f"  saved to {sol.save(Path(args.save) / 'nominal')}")
    T = orbit.period * orbit.time_scale
    ts = args.ts if args.ts is not None else T / 64
    options = MpcOptions(horizon=args.horizon, sample_time=ts, disturbance_gain=args.disturbance_gain)
    bounds = prob.ocp.spec.bounds
    print(
        f"{prob.name}: period {T:.3f} s, {len(orbit.starts)} intervals; NMPC N = {args.horizon}, "
        f"ts = {ts:.4g} s ({args.horizon * ts:.3g} s ahead), {options.qp_solver}, "
        f"disturbance gain {options.disturbance_gain:g}"
    )
    t0 = time.process_time()
    TrackingMpc(orbit, options, bounds)  # compiles (or loads) the kernels
    print(f"NMPC build (kernels compiled or read from the cache): {time.process_time() - t0:.1f} s CPU")
    if args.solvers:
        time_solvers(orbit, options, bounds, min(args.periods, 0.5))
    gains = periodic_lqr(orbit, LqrOptions())
    factors = [float(f) for f in args.limits.split(",") if f]
    disturbance = dict(DISTURBANCE)
    if args.reference_height is not None:
        disturbance["parameters"] = {"environment.reference_height": args.reference_height}
    wind = wind_along_orbit(orbit, disturbance.get("parameters"))
    print(f"\nshear_gust along the nominal orbit: {wind.summary()}")
    replanned = None
    if args.replan and args.replanned:
        replanned = saved_replan(prob, args.replanned, disturbance.get("parameters"))
        print(f"re-planned solution read from {args.replanned}: objective {replanned.objective:.6g}")
    elif args.replan:
        rp = replan_in_shear(prob, sol, parameters=disturbance.get("parameters"))
        steps = ", ".join(f"{a:.3g}: {s}" for a, s in rp.steps)
        print(f"re-planned in the shear ({rp.cpu_s:.1f} s CPU; exponent steps {steps})")
        if rp.success:
            replanned = OptimalOrbit.from_solution(rp.solution)
            if args.save:
                print(f"  saved to {rp.solution.save(Path(args.save) / 'replanned')}")
            ratios = ", ".join(f"{k} {v:.2f}x" for k, v in peak_ratios(replanned, orbit).items())
            T_rp = replanned.period * replanned.time_scale
            print(
                f"  objective {rp.solution.objective:.6g} "
                f"({relative(rp.solution.objective, orbit.objective)} vs nominal), period {T_rp:.3f} s; "
                f"peak decisions in units of the nominal peaks: {ratios}"
            )
    print(f"\n{args.periods:g} periods; perturbed plant: {disturbance}\n")
    print(header())
    if not args.no_nominal:
        print(mpc_row(orbit, options, bounds, None, args.periods, {}), flush=True)
        print(lqr_row(orbit, gains, bounds, None, args.periods, {}), flush=True)
    for f in factors:
        print(mpc_row(orbit, options, bounds, f, args.periods, disturbance), flush=True)
        print(lqr_row(orbit, gains, bounds, f, args.periods, disturbance), flush=True)
    if replanned is not None:
        ratios = ", ".join(f"{k} {v:.2f}x" for k, v in peak_ratios(replanned, orbit).items())
        print(f"  re-planned peak decisions in units of the nominal peaks: {ratios}")
        # the re-planned model flies the shear wind with no gust: the plant's gust restored
        names = list(prob.parameters)
        plant = {
            **disturbance,
            "wind": None,
            "parameters": {**disturbance.get("parameters", {}), GUST: float(prob.p[names.index(GUST)])},
        }
        gains_r = periodic_lqr(replanned, LqrOptions())
        for f in factors:
            print(mpc_row(replanned, options, bounds, f, args.periods, plant, orbit, "NMPC rp"), flush=True)
            print(lqr_row(replanned, gains_r, bounds, f, args.periods, plant, orbit, "LQR rp"), flush=True)


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
