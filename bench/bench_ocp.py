"""Cost of the bundled optimal-control problems.

For each problem (default: every bundled problem with an ``[ocp]`` section) prints the
NLP size, the time to build the NLP and its derivatives, the guess simulation, IPOPT
iterations and solve time per homotopy stage, the objective, the period, the
re-simulation errors and the peak resident memory of the process. CPU time includes the
C compiler's when a problem compiles its derivative kernels (``[ocp.solver] compile``);
compiled kernels are cached (see ``laksa_ocp.ocp.native``), so a second run of the same
problem does not compile again.

With mesh refinement (``[ocp.refinement]`` or ``--refine N``) the problem is solved on
its declared grid first, and that result is printed on its own line (``declared``);
then the refinement runs, and the next line gives the refined solution: the sizes of
the final grid, iterations and times added up over both, and ``grid`` listing the
interval counts pass by pass.

Every IPOPT run (homotopy stage, grid, refinement pass) is listed under its problem with
its iterations, wall and CPU seconds and the iterations that needed an inertia
correction (a regularised KKT matrix: the non-convexity met on the way).

Reproducibility: ``--perturb EPS --seeds 1 2 3`` solves each problem once from the
declared cold start and once per seed from the start perturbed by ``EPS`` (relative,
:mod:`laksa_ocp.ocp.multistart`), and prints the spread of the optima; run it under
``OPENBLAS_NUM_THREADS``/``--blas-threads`` 1 and 2 to see the BLAS's share. The
problems run smallest first (collocation states of the declared grid), and with several
problems a last table says which ones stay within the 0.5 % band.

Run: ``python bench/bench_ocp.py [problem ...] [--intervals N] [--refine N]
[--perturb EPS --seeds S ...] [--blas-threads N]``
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import replace

import laksa_ocp as lk
from laksa_ocp.ocp import refine as refine_solution
from laksa_ocp.ocp.problem_setup import solve_problem
from laksa_ocp.resources import bundled_problems

#: the reproducibility band of a bundled problem's optimum (relative objective spread)
SAME_OPTIMUM = 5e-3


def ocp_problems() -> list[str]:
    """Every bundled problem with an ``[ocp]`` section, the smallest NLPs first."""
    sized = []
    for name in bundled_problems():
        prob = lk.load_problem(name)
        if prob.ocp is not None:
            sized.append((nlp_size(prob), name))
    return [name for _, name in sorted(sized)]


def nlp_size(prob) -> int:
    """Collocation states of the declared grid (states x intervals x degree): the cheap
    ordering key of the problems, known before any NLP is built."""
    col = prob.ocp.spec.collocation
    return prob.model.n_states * col.intervals * col.degree


def children_cpu() -> float:
    """CPU seconds of finished child processes (the C compiler of compiled kernels)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def bench(
    name: str,
    intervals: int | None,
    refine: int | None = None,
    perturbation: float = 0.0,
    seed: int | None = None,
    blas_threads: int | None = None,
) -> list[dict]:
    """Rows of the table: the declared grid's solve, then (with refinement) the
    refined solution, whose times include the declared grid's."""
    prob = lk.load_problem(name)
    setup = prob.ocp
    if blas_threads is not None:
        spec = setup.spec
        setup = replace(setup, spec=replace(spec, solver=replace(spec.solver, blas_threads=blas_threads)))
    passes = prob.ocp.spec.refinement.passes if refine is None else refine
    t0 = time.perf_counter()
    cpu0 = time.process_time() + children_cpu()

    def measured(sol) -> dict:
        return row(name, sol, time.perf_counter() - t0, time.process_time() + children_cpu() - cpu0)

    sol = solve_problem(prob, setup, intervals=intervals, refine=0, perturbation=perturbation, seed=seed)
    rows = [measured(sol)]
    if seed is not None:
        rows[0]["problem"] += f" (seed {seed})"
    if passes > 0 and sol.success:
        rows[0]["problem"] += " (declared)"
        rows.append(measured(refine_solution(sol, replace(prob.ocp.spec.refinement, passes=passes))))
    return rows


def row(name: str, sol, wall: float, cpu: float) -> dict:
    st = sol.stats
    return {
        "problem": name,
        "success": sol.success,
        "variables": st["variables"],
        "constraints": st["constraints"],
        "build_s": st["build_s"],
        "iterations": st["iterations"],
        "solve_s": st["solve_s"],
        "stages": st.get("stages", []),
        "multistart": st.get("multistart"),
        "total_wall_s": wall,
        "total_cpu_s": cpu,
        "objective": sol.objective,
        "period_s": sol.period,
        "interval_error": sol.interval_error,
        "resimulation_error": sol.resimulation_error,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "grid": "->".join(str(r["intervals"]) for r in st["refinement"]["passes"])
        if "refinement" in st
        else str(sol.transcription.N),
    }


def print_row(r: dict, refined: bool) -> None:
    """One problem's line and its IPOPT runs (on a refined row, the passes' only)."""
    print(
        f"{r['problem']:32s} {'yes' if r['success'] else 'NO':3s} {r['variables']:6d} "
        f"{r['constraints']:6d} {r['build_s']:8.2f} {r['iterations']:5d} {r['solve_s']:8.2f} "
        f"{r['total_wall_s']:8.2f} {r['total_cpu_s']:7.2f} {r['objective']:11.5g} "
        f"{r['period_s']:9.3f} {r['interval_error']:9.2e} {r['resimulation_error']:9.2e} "
        f"{r['peak_rss_mb']:7.0f}  {r['grid']}"
    )
    ms = r.get("multistart")
    if ms and not refined:
        for k, st in enumerate(ms["starts"]):
            kept = " (kept)" if k == ms["kept"] else ""
            print(
                f"    start {k} (horizon guess x{st['horizon_factor']:g}, seed {st['seed']}): "
                f"{st['status']}, {st['objective']:.6g} at {st['period_s']:.3f} s, "
                f"{st['iterations']} it{kept}"
            )
    for s in r["stages"]:
        if refined and not s.get("pass"):
            continue
        grid = f", {s['intervals']} intervals" if "intervals" in s else ""
        what = f"refinement pass {s['pass']}" if s.get("pass") else f"stage s={s['s']:g}"
        cpu = f", {s['cpu_s']:.2f} s CPU" if "cpu_s" in s else ""
        corr = f", {s['inertia_corrections']} inertia corrections" if "inertia_corrections" in s else ""
        print(
            f"    {what} ({s['horizon']}{grid}): {s['status']}, {s['iterations']} it, "
            f"{s['solve_s']:.2f} s{cpu}{corr}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*")
    ap.add_argument("--intervals", type=int)
    ap.add_argument("--refine", type=int, help="mesh refinement passes (overrides the problem)")
    ap.add_argument("--perturb", type=float, default=0.0, help="relative perturbation of the cold start")
    ap.add_argument("--seeds", type=int, nargs="*", default=[], help="one perturbed solve per seed")
    ap.add_argument("--blas-threads", type=int, help="threads of MUMPS' BLAS (overrides the problem)")
    args = ap.parse_args()
    names = args.problems or ocp_problems()
    print(
        f"{'problem':32s} {'ok':3s} {'vars':>6s} {'cons':>6s} {'build s':>8s} {'iter':>5s} "
        f"{'solve s':>8s} {'total s':>8s} {'cpu s':>7s} {'objective':>11s} {'period s':>9s} "
        f"{'interval':>9s} {'horizon':>9s} {'RSS MB':>7s}  grid"
    )
    seeds: list[int | None] = [None] + list(args.seeds) if args.perturb > 0 else [None]
    spreads = []
    for name in names:
        declared = []
        for seed in seeds:
            rows = bench(name, args.intervals, args.refine, args.perturb, seed, args.blas_threads)
            for n, r in enumerate(rows):
                print_row(r, refined=n > 0)
                sys.stdout.flush()
                if n == 0 and r["success"]:
                    declared.append(r["objective"])
        if len(seeds) > 1:
            lo, hi = min(declared, default=float("nan")), max(declared, default=float("nan"))
            line = (
                f"{name}: {len(declared)} of {len(seeds)} starts converged "
                f"(perturbation {args.perturb:g}); declared-grid objective {lo:.6g} ... {hi:.6g}, "
                f"spread {(hi - lo) / abs(hi):.2%}"
            )
            print("  " + line, flush=True)
            same = len(declared) == len(seeds) and (hi - lo) <= SAME_OPTIMUM * abs(hi)
            band = "within" if same else "OUTSIDE"
            spreads.append(f"  {band:7s} {line}")
    if len(spreads) > 1:
        print(f"spread of the optima (same optimum: every start converged, within {SAME_OPTIMUM:.1%}):")
        print("\n".join(spreads))
    print(
        "interval: max relative mismatch re-integrating each interval from its node; "
        "horizon: flying the whole period open loop"
    )


if __name__ == "__main__":
    main()
