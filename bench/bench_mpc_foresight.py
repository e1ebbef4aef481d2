"""Can the perturbed plant be flown within the limits at all? Foresight flight, then NMPC levers.

On ``kite_surf/optimal_steering`` (16 intervals by default) the orbit is re-planned in
the plant's sheared wind (:mod:`laksa_ocp.ocp.mpc_replan`); the plant adds LAKSA's gust
and a 10 % larger lift slope (``aero.Czalpha`` x 1.1), the decisions are limited to
``F`` times their nominal optimal peak.

1. Foresight (:func:`laksa_ocp.ocp.mpc_foresight.fly_with_foresight`): for each ``F``
   of ``--factors`` and each grid of ``--intervals-per-period``, the flight closest to
   the re-planned orbit over ``--periods`` periods by direct collocation on the plant's
   own dynamics (gust and lift error known), every bound hard, from the orbit's start.
   A converged solve: the limits allow the flight; IPOPT's local infeasibility: not.
2. With ``--nmpc``: NMPC flights on that plant at the first ``F``, one per lever:
   horizon ``N``, SQP iterations per sample, the reference (the re-planned orbit; the
   same with the gust previewed in the controller's model, the plant's
   ``environment.gust_amplitude``: the wind is a known function of time in the model,
   so the preview is exact; or the foresight flight itself, solved over one period
   more than flown, with the gust previewed: a reference within the limits), and the
   disturbance estimate's gain (the lift-slope error stays unknown to the controller).
   The RMS deviation is from the reference tracked.

Run: ``python bench/bench_mpc_foresight.py [--folder DIR/nominal --replanned
DIR/replanned] [--intervals 16] [--factors 1.5,1.2,1] [--periods 2]
[--intervals-per-period 16,32] [--nmpc] [--variants N:iterations:preview:gain,...]
[--save DIR]``. Times are CPU seconds of this process (shared machine: wall longer).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import laksa_ocp as lk
from laksa_ocp.ocp import load_solution
from laksa_ocp.ocp.flight import FlightOptions, PlantSpec
from laksa_ocp.ocp.mpc import MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import mpc_run
from laksa_ocp.ocp.mpc_foresight import (
    fly_with_foresight,
    foresight_orbit,
    peak_limits,
    with_known_parameters,
)
from laksa_ocp.ocp.mpc_replan import GUST, SHEAR, replan_in_shear, shear_problem
from laksa_ocp.ocp.reference import OptimalOrbit

LIFT_ERROR = {"aero.Czalpha": 1.1}
PLANT = FlightOptions(rtol=1e-7, atol=1e-9)
#: horizon : SQP iterations per sample : reference (0 the re-planned orbit, 1 the same
#: with the gust previewed, 2 the foresight flight with the gust previewed) : disturbance gain
VARIANTS = "10:1:0:1,30:1:0:1,10:3:0:1,10:1:1:1,30:3:1:1,10:1:2:1,30:3:2:1"


def orbits(args, prob) -> tuple[OptimalOrbit, OptimalOrbit]:
    """The nominal and the re-planned orbit, read (``--folder``, ``--replanned``) or solved."""
    if args.folder:
        nominal = OptimalOrbit.from_saved(load_solution(args.folder), prob)
        sheared = shear_problem(prob)
        exponent = {SHEAR: float(prob.parameters[SHEAR])}
        replanned = OptimalOrbit.from_saved(load_solution(args.replanned), sheared, parameters=exponent)
        print(f"orbits read from {args.folder} and {args.replanned}")
        return nominal, replanned
    c0 = time.process_time()
    sol = prob.solve(intervals=args.intervals, refine=0)
    rp = replan_in_shear(prob, sol)
    print(
        f"nominal {sol.status} {sol.objective:.6g}; re-planned {rp.success} "
        f"({time.process_time() - c0:.1f} s CPU)"
    )
    if not rp.success:
        raise SystemExit(f"re-plan failed: {rp.steps}")
    if args.save:
        sol.save(Path(args.save) / "nominal")
        rp.solution.save(Path(args.save) / "replanned")
    return OptimalOrbit.from_solution(sol), OptimalOrbit.from_solution(rp.solution)


def nmpc_row(replanned, nominal, prob, factor, periods, spec: str, plan=None) -> str:
    """One NMPC flight on the perturbed plant (``spec``: ``N:iterations:reference:gain``;
    ``plan()``: the foresight flight over one period more than flown, for reference 2)."""
    n, iters, preview, gain = spec.split(":")
    gust = float(prob.parameters[GUST])
    model_orbit = with_known_parameters(replanned, {GUST: gust}) if int(preview) else replanned
    fly = periods
    if int(preview) == 2:
        model_orbit = foresight_orbit(plan(), model_orbit)
        fly = periods * replanned.period / model_orbit.period  # in units of the plan's horizon
    T = nominal.period * nominal.time_scale
    options = MpcOptions(
        horizon=int(n), sample_time=T / 64, iterations=int(iters), disturbance_gain=float(gain)
    )
    c0 = time.process_time()
    ctrl = TrackingMpc(model_orbit, options, prob.ocp.spec.bounds, peak_limits(nominal, factor))
    rep = mpc_run(ctrl, fly, parameters={GUST: gust}, parameter_factors=LIFT_ERROR, options=PLANT)
    c = rep.solve_cpu_s
    ts = rep.sample_time
    status = "" if rep.trajectory.completed else f" ({rep.trajectory.status})"
    return (
        f"{n:>3s} {iters:>5s} {('orbit', 'preview', 'plan')[int(preview)]:>7s} {gain:>4s} "
        f"{rep.periods * model_orbit.period / replanned.period:7.2f} "
        f"{rep.rms_error:8.3g} {len(rep.failed_steps):6d} "
        f"{1e3 * c.mean():6.1f}/{1e3 * c.max():6.1f} ({100 * c.mean() / ts:.1f}/{100 * c.max() / ts:.1f} %) "
        f"{time.process_time() - c0:7.1f}{status}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="kite_surf/optimal_steering")
    ap.add_argument("--folder", default=None, help="nominal solution folder (with --replanned)")
    ap.add_argument("--replanned", default=None, help="re-planned solution folder")
    ap.add_argument("--intervals", type=int, default=16)
    ap.add_argument("--factors", default="1.5,1.2,1", help="decision limits, times the nominal peak")
    ap.add_argument("--periods", type=float, default=2)
    ap.add_argument("--intervals-per-period", default="16,32")
    ap.add_argument("--nmpc", action="store_true", help="also fly the NMPC levers at the first factor")
    ap.add_argument("--variants", default=VARIANTS, help="N:iterations:preview:gain, comma-separated")
    ap.add_argument("--save", default=None, help="write the solved orbits here")
    args = ap.parse_args()
    if bool(args.folder) != bool(args.replanned):
        ap.error("--folder and --replanned go together")
    prob = lk.load_problem(args.problem)
    nominal, replanned = orbits(args, prob)
    gust = float(prob.parameters[GUST])
    plant = PlantSpec(parameters={GUST: gust}, parameter_factors=LIFT_ERROR)
    factors = [float(f) for f in args.factors.split(",") if f]
    print(
        f"\nforesight flights of the re-planned orbit, {args.periods:g} periods, plant: gust {gust:g}, "
        f"{LIFT_ERROR}; limits in units of the nominal peaks"
    )
    for n in (int(a) for a in args.intervals_per_period.split(",") if a):
        for f in factors:
            r = fly_with_foresight(
                replanned,
                prob.ocp.spec,
                factor=f,
                peaks_of=nominal,
                periods=args.periods,
                intervals_per_period=n,
                plant=plant,
            )
            print(f"  {n} intervals/period: {r.summary()}", flush=True)
    if not args.nmpc:
        return
    print(f"\nNMPC of the re-planned orbit at {factors[0]:g}x, {args.periods:g} periods, ts = T/64")
    print("  N iter.     ref gain periods  RMS dev failed solve ms CPU mean/max (% of ts)  CPU s")
    plans = []

    def plan():
        if not plans:
            plans.append(
                fly_with_foresight(
                    replanned,
                    prob.ocp.spec,
                    factor=factors[0],
                    peaks_of=nominal,
                    periods=args.periods + 1,
                    plant=plant,
                )
            )
            print(f"  plan: {plans[0].summary()}", flush=True)
        return plans[0]

    for spec in (s for s in args.variants.split(",") if s):
        print(nmpc_row(replanned, nominal, prob, factors[0], args.periods, spec, plan), flush=True)


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
