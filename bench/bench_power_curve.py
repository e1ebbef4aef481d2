"""Benchmark a power curve: one parametric NLP built once, then re-solved per wind speed.

Prints, for a problem and a range of wind speeds (``laksa-ocp power-curve``'s
continuation, :mod:`laksa_ocp.ocp.power_curve`): the first solve (the problem's cold
start at its own wind speed) with its NLP-and-solver build time, then per point the
build time (zero once the NLP and the warm-start solver are built), the CPU time
(process time: user + sys of this process, IPOPT, the interval re-simulation and any
retries included), the iterations and the status; and, for comparison, the build time
of a non-parametric NLP rebuilt at one other wind speed (what each point cost before).

The first solve is ``optimize``'s (the problem's declared path, refinement included
unless ``--refine 0``), then its re-solve on the parametric NLP. Per point: the mean
power, the maximum tension and whether the tension bound is active there (the rated
region), and whether the point's CPU is within the target of 10 s (printed, never
asserted).

Run:  python bench/bench_power_curve.py [problem] [--wind 6:10:1] [--refine N]
(default kite_flex/pumping_cycle), e.g.
python bench/bench_power_curve.py kite_flex/ap2_pumping --wind 4:16:1.
Figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import statistics
import time

import laksa_ocp as lk
from laksa_ocp.ocp.collocation import Transcription
from laksa_ocp.ocp.power_curve import WIND, power_curve, tension_at_bound, wind_values
from laksa_ocp.ocp.solve import build_solver


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default="kite_flex/pumping_cycle")
    ap.add_argument("--wind", default="6:10:1", help="wind speeds START:STOP:STEP [m/s]")
    ap.add_argument("--intervals", type=int, default=None)
    ap.add_argument("--refine", type=int, default=None, help="refinement passes of the first solve")
    ap.add_argument("--target-cpu", type=float, default=10.0, help="CPU target per point after the first [s]")
    args = ap.parse_args()
    prob = lk.load_problem(args.problem)
    winds = wind_values(args.wind)
    t0 = time.process_time()
    curve = power_curve(prob, winds, intervals=args.intervals, refine=args.refine, print_level=0)
    total = time.process_time() - t0
    s = curve.start
    n_good, n = len(curve.converged), len(curve.points)
    print(f"{prob.name}: {n_good} of {n} points converged, {total:.1f} s CPU in all")
    print(
        f"  first solve at {s.wind:g} m/s (optimize's path): NLP and solver build {s.build_s:.2f} s, "
        f"{s.cpu_s:.2f} s CPU, {s.iterations} iterations, {s.status}, mean power {s.mean_power:.6g} W"
    )
    r = curve.resolve
    if r is not None:
        print(
            f"  its re-solve on the parametric NLP: build {r.build_s:.2f} s, {r.cpu_s:.2f} s CPU, "
            f"{r.iterations} iterations, {r.status}, mean power {r.mean_power:.6g} W"
        )
    bound = curve.tension_limit
    print(f"  tension bound: {'none' if bound is None else f'{bound:g} N'}")
    print(
        f"  {'wind':>6} {'power [W]':>10} {'T max [N]':>10} {'bound':>5} {'build [s]':>10} {'CPU [s]':>8} "
        f"{'iter':>5} {'<=' + format(args.target_cpu, 'g') + ' s':>7}  status"
    )
    for pt in curve.points:
        first = pt is s
        within = "(first)" if first else ("yes" if pt.cpu_s <= args.target_cpu else "NO")
        active = "yes" if tension_at_bound(pt, bound) else "-"
        print(
            f"  {pt.wind:6.2f} {pt.mean_power:10.1f} {pt.max_tension:10.1f} {active:>5} {pt.build_s:10.4f} "
            f"{pt.cpu_s:8.2f} {pt.iterations:5d} {within:>7}  {pt.status}"
        )
    others = [pt for pt in curve.points if pt is not s]
    if others:
        cpu = [pt.cpu_s for pt in others]
        over = sum(c > args.target_cpu for c in cpu)
        print(
            f"  CPU per point after the first: median {statistics.median(cpu):.2f} s, max {max(cpu):.2f} s; "
            f"{over} of {len(cpu)} over {args.target_cpu:g} s"
        )
    print(f"  cut-in {curve.cut_in}, rated {curve.rated} (m/s, among the points)")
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
