"""Benchmark the periodic-orbit shooting on KiteFlex figure-of-eight steering.

Prints the wall time of: building the segment integrators, one period without
sensitivities, one exact monodromy (CVODES forward sensitivities), a central-difference
monodromy for comparison, and the full correction ``Problem.periodic_orbit()`` (Newton
from LAKSA's guess, Floquet multipliers, the orbit's trajectory).

Run:  python bench/bench_periodic_orbit.py [problem] [--tol 1e-10] [--repeat 3]
(default problem kite_flex/steering). Figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import laksa_ocp as lk
from laksa_ocp.periodic import FlowMap, PeriodicOptions, finite_difference_monodromy


def best_of(repeat: int, fn) -> tuple[float, object]:
    """Shortest wall time of ``repeat`` calls and the last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default="kite_flex/steering")
    ap.add_argument("--tol", type=float, default=1e-10, help="integrator rtol = atol")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    prob = lk.load_problem(args.problem)
    p, x0 = prob.p, prob.initial_state()
    T = (
        prob.law.period(prob.model, p)
        if prob.periodic is None or prob.periodic.period is None
        else prob.periodic.period
    )
    opts = PeriodicOptions(rtol=args.tol, atol=args.tol)
    t0 = time.perf_counter()
    flow = FlowMap(prob.system, opts)
    flow(x0, p, T)  # first call: builds the segment integrator chain
    build = time.perf_counter() - t0
    segs = flow.segments(p, T)
    print(f"{args.problem}: {prob.system.n_states} states, period {T:g} tau, segments {segs.tolist()}")
    print(f"  rtol = atol = {args.tol:g}, wall times (best of {args.repeat})")
    print(f"  build + first period               {build:8.3f} s")
    t_plain, xf = best_of(args.repeat, lambda: flow(x0, p, T))
    err = np.max(np.abs(xf - x0))
    print(f"  one period, no sensitivities       {t_plain:8.3f} s   (error of the guess {err:.3e})")
    t_mono, (_, M) = best_of(args.repeat, lambda: flow.with_jacobian(x0, p, T))
    print(f"  one exact monodromy                {t_mono:8.3f} s   ({t_mono / t_plain:.0f}x one period)")
    t_fd, Mfd = best_of(1, lambda: finite_difference_monodromy(prob.system, x0, T, p, h=1e-6, flow=flow))
    dM = np.max(np.abs(Mfd - M))
    print(f"  central-difference monodromy       {t_fd:8.3f} s   (h = 1e-6; max |M_fd - M| = {dM:.2e})")
    t_full, orbit = best_of(1, prob.periodic_orbit)
    n_mono = len(orbit.timings["monodromy"])
    print(
        f"  full correction periodic_orbit()   {t_full:8.3f} s   ({orbit.status}: error "
        f"{orbit.initial_error:.3e} -> {orbit.error:.3e} in {orbit.iterations} step(s), "
        f"{n_mono} monodromies, trajectory of {len(orbit.trajectory)} points)"
    )
    mu = orbit.floquet.multipliers
    print("  leading Floquet multipliers        " + ", ".join(f"{m.real:.6f}" for m in mu[:3]))


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
