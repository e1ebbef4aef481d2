"""Benchmark an equilibrium branch: the KiteSurf wind-speed branch (3 to 15 m/s) with
about 100 points, eigenvalues at every point and the two Hopf points refined.

Prints the CPU time (process time: user + sys of this process) of ``Problem.branch``
with the residual and Jacobian kernel compiled (after a first call that compiles it or
loads it from the cache, not counted; its compiler time is printed apart), the median of
``--repeat`` runs, and the same with the interpreted kernel. The problem's own
equilibrium (LAKSA's guess, Newton) is part of each run.

Run:  python bench/bench_branch.py [problem] [--points 100] [--repeat 5]
(default problem kite_surf/branch_wind_speed). Figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import statistics
import time

import numpy as np

import laksa_ocp as lk


def _children_cpu() -> float:
    """CPU time (user + sys) of finished child processes (the C compiler)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def cpu_runs(repeat: int, fn) -> tuple[list[float], object]:
    """CPU times of ``repeat`` calls and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return times, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problem", nargs="?", default="kite_surf/branch_wind_speed")
    ap.add_argument("--points", type=int, default=100, help="target number of points (sets the step)")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    prob = lk.load_problem(args.problem)
    base = prob.branch_settings.options
    # a constant step: the branch's scaled arclength (states dimensionless, parameter
    # range 1) over the number of steps
    first = prob.branch(options=dataclasses.replace(base, compile=False))
    scale = abs(prob.branch_settings.stop - prob.branch_settings.start)
    x = np.column_stack([first.y, first.values / scale])
    step = float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1))) / (args.points - 1)
    opts = dataclasses.replace(base, initial_step=step, max_step=step, min_step=min(base.min_step, step))
    for compiled in (True, False):
        o = dataclasses.replace(opts, compile=compiled)
        t0, w0, c0 = time.process_time(), time.perf_counter(), _children_cpu()
        prob.branch(options=o)  # builds (compiles or loads) the kernel
        first, first_wall = time.process_time() - t0, time.perf_counter() - w0
        compiler = _children_cpu() - c0
        times, b = cpu_runs(args.repeat, lambda o=o: prob.branch(options=o))
        kind = "compiled" if compiled else "interpreted"
        print(
            f"{args.problem}: {len(b)} points, {len(b.bifurcations)} bifurcations, {kind} kernel: "
            f"median {statistics.median(times):.3f} s CPU (min {min(times):.3f}, max {max(times):.3f}, "
            f"{args.repeat} runs); first call {first:.2f} s CPU + {compiler:.1f} s in the C compiler, "
            f"{first_wall:.1f} s wall"
        )
    print(b.summary())


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
