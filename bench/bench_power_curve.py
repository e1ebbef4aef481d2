"""Benchmark a power curve: one parametric NLP built once, then re-solved per wind speed.

Prints, for a problem and a range of wind speeds (``laksa-ocp power-curve``'s
continuation, :mod:`laksa_ocp.ocp.power_curve`): the first solve (the problem's cold
start at its own wind speed) with its NLP-and-solver build time, then per point the
build time (zero once the NLP and the warm-start solver are built), the CPU time
(process time: user + sys of this process, IPOPT, the interval re-simulation and any
retries included), the iterations and the status; and, for comparison, the build time
of a non-parametric NLP rebuilt at one other wind speed (what each point cost before).

Run:  python bench/bench_power_curve.py [problem] [--wind 6:10:1]
(default kite_flex/pumping_cycle). Figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import laksa_ocp as lk
from laksa_ocp.ocp.collocation import Transcription
from laksa_ocp.ocp.power_curve import WIND, power_curve, wind_values
from laksa_ocp.ocp.solve import build_solver


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default="kite_flex/pumping_cycle")
    ap.add_argument("--wind", default="6:10:1", help="wind speeds START:STOP:STEP [m/s]")
    ap.add_argument("--intervals", type=int, default=None)
    args = ap.parse_args()
    prob = lk.load_problem(args.problem)
    winds = wind_values(args.wind)
    t0 = time.process_time()
    curve = power_curve(prob, winds, intervals=args.intervals, print_level=0)
    total = time.process_time() - t0
    s = curve.start
    n_good, n = len(curve.converged), len(curve.points)
    print(f"{prob.name}: {n_good} of {n} points converged, {total:.1f} s CPU in all")
    print(
        f"  first solve at {s.wind:g} m/s (cold start): NLP and solver build {s.build_s:.2f} s, "
        f"{s.cpu_s:.2f} s CPU, {s.iterations} iterations, {s.status}"
    )
    print(f"  {'wind':>6} {'build [s]':>10} {'CPU [s]':>8} {'iter':>5}  status")
    for pt in curve.points:
        print(f"  {pt.wind:6.2f} {pt.build_s:10.4f} {pt.cpu_s:8.2f} {pt.iterations:5d}  {pt.status}")
    others = [pt for pt in curve.points if pt.success and pt.wind != s.wind]
    if others:
        print(f"  median CPU per point after the first: {statistics.median(pt.cpu_s for pt in others):.2f} s")
    # what a rebuilt (non-parametric) NLP costs at another wind speed
    p = prob.p.copy()
    p[list(prob.parameters).index(WIND)] = winds[0]
    spec = s.solution.transcription.spec
    t0 = time.process_time()
    tr = Transcription(prob.model, p, spec)
    build_solver(tr)
    rebuild = time.process_time() - t0
    print(f"  a non-parametric NLP and its solver rebuilt at {winds[0]:g} m/s: {rebuild:.2f} s CPU")


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
