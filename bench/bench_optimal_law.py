"""Flying the optimal KiteSurf steering law: TV-LQR build time, closed-loop
real-time factor, Floquet multipliers open and closed loop.

Run: ``python bench/bench_optimal_law.py [--intervals N] [--periods M] [--folder F]``
(``--folder``: a solution written by ``laksa-ocp optimize``; default: solve now).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import laksa_ocp as lk
from laksa_ocp.ocp import load_solution
from laksa_ocp.ocp.flight import FlightOptions, open_loop_report, orbit_multipliers, tracking_run
from laksa_ocp.ocp.optimal_law import OptimalControlLaw
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.tvlqr import LqrOptions, periodic_lqr


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=None)
    ap.add_argument("--periods", type=int, default=10)
    ap.add_argument("--folder", default=None)
    ap.add_argument("--input-weight", type=float, default=1e-2)
    args = ap.parse_args()
    prob = lk.load_problem("kite_surf/optimal_steering")
    t0 = time.perf_counter()
    if args.folder:
        orbit = OptimalOrbit.from_saved(load_solution(args.folder), prob)
        print(f"solution read from {args.folder}")
    else:
        sol = prob.solve(intervals=args.intervals)
        print(f"OCP solve {time.perf_counter() - t0:.1f} s: {sol.status}, objective {sol.objective:.4f}")
        orbit = OptimalOrbit.from_solution(sol)
    T = orbit.period
    print(f"orbit: {len(orbit.starts)} intervals, period {T:.4f} tau = {T * orbit.time_scale:.3f} s")

    ol = open_loop_report(orbit, periods=2, floquet=False)
    print(ol.summary())

    opts = LqrOptions(input_weight=args.input_weight)
    g = periodic_lqr(orbit, opts)
    print(
        f"TV-LQR (q = {opts.state_weight:g}, r = {opts.input_weight:g}): built in {g.build_s:.2f} s, "
        f"{g.periods} backward periods, periodicity {g.periodicity:.1e}, "
        f"A/B interpolation error {g.interpolation_error:.1e}"
    )
    mono = FlightOptions(rtol=1e-8, atol=1e-10)
    for label, law in (("open loop", OptimalControlLaw(orbit)), ("closed loop", OptimalControlLaw(orbit, g))):
        t = time.perf_counter()
        fl = orbit_multipliers(law, options=mono)
        mu = fl.multipliers
        print(
            f"{label}: monodromy {time.perf_counter() - t:.1f} s, max |mu| {np.max(np.abs(mu)):.4g}; "
            "largest five |mu|: " + ", ".join(f"{abs(m):.3g}" for m in mu[:5])
        )
    law = OptimalControlLaw(orbit, g)
    fo = FlightOptions(rtol=1e-8, atol=1e-10)
    nominal = tracking_run(law, periods=args.periods, options=fo)
    print(f"nominal plant, {args.periods} periods:\n" + nominal.summary())
    for factors in ({"aero.Czalpha": 1.1}, {"aero.Cnbeta": 1.1}):
        rep = tracking_run(
            law, periods=args.periods, wind="shear_gust", parameter_factors=factors, options=fo
        )
        print(f"gusty sheared wind + {factors}, {args.periods} periods:\n" + rep.summary())


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
