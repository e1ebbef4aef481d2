"""Periodic TV-LQR of the pumping cycles: gains build time, start-up of a flight from a
saved law (``gains.npz``), closed-loop real-time factor.

Run:  python bench/bench_tvlqr.py [--folder PROBLEM=DIR ...] [--periods M] [problem ...]

Default problems ``kite_flex/pumping_cycle`` (the README's main command) and
``kite_flex/ap2_pumping``; each is solved first (``laksa-ocp optimize`` would write the
same folder) unless ``--folder problem=DIR`` names a solution folder. Figures are CPU
seconds (``time.process_time``, user + sys of this process), medians of three runs:

* ``gains s``: :func:`~laksa_ocp.ocp.tvlqr.periodic_lqr` from a fresh orbit object
  (linearisation along the orbit included; its compiled kernel is built by a first,
  untimed run, whose time is printed as ``first s``);
* ``start s``: reading the solution folder, the orbit, the saved gains and building the
  flight's integrator, i.e. what a flight of a saved law spends before integrating;
* ``flight s``: :func:`~laksa_ocp.ocp.flight.tracking_run` over ``--periods`` periods
  (default 3), trajectory and every model output at every sample included; real-time
  factor = simulated seconds / that CPU time, with the default CVODES method (BDF,
  Newton) and, as ``Adams x``, with Adams and functional iterations
  (``FlightOptions(multistep="adams", iteration="functional")``).
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path


def cpu_median(f, repeat: int = 3):
    """``(median CPU seconds, last result)`` of ``f()``."""
    times, out = [], None
    for _ in range(repeat):
        c0 = time.process_time()
        out = f()
        times.append(time.process_time() - c0)
    return statistics.median(times), out


def bench(name: str, folder: Path | None, periods: int) -> dict:
    import laksa_ocp as lk
    from laksa_ocp.ocp import load_solution
    from laksa_ocp.ocp.flight import FlightOptions, Flyer, tracking_run
    from laksa_ocp.ocp.optimal_law import OptimalControlLaw
    from laksa_ocp.ocp.reference import OptimalOrbit
    from laksa_ocp.ocp.tvlqr import load_gains, periodic_lqr, save_gains
    from laksa_ocp.system import System

    prob = lk.load_problem(name)
    if folder is None:
        c0 = time.process_time()
        sol = prob.solve()
        solve_s = time.process_time() - c0
        folder = Path(tempfile.mkdtemp(prefix="tvlqr_bench_")) / "solution"
        sol.save(folder)
    else:
        solve_s = float("nan")
    saved = load_solution(folder)
    orbit = OptimalOrbit.from_saved(saved, prob)
    c0 = time.process_time()
    gains = periodic_lqr(orbit)
    first = time.process_time() - c0
    gains_s, gains = cpu_median(lambda: periodic_lqr(OptimalOrbit.from_saved(saved, prob)))
    save_gains(gains, orbit, folder)
    opts = FlightOptions(rtol=prob.sim_options.rtol, atol=prob.sim_options.atol)

    def start():
        o = OptimalOrbit.from_saved(load_solution(folder), prob)
        g = load_gains(folder, o)
        assert g is not None, "saved gains not found"
        law = OptimalControlLaw(o, g)
        Flyer(System(o.model, law), opts)
        return law

    start()  # the flight's kernels built (and compiled) once
    start_s, law = cpu_median(start)
    tracking_run(law, periods=1, options=opts)
    flight_s, rep = cpu_median(lambda: tracking_run(law, periods=periods, options=opts))
    tr = rep.flight.trajectory
    nonstiff = replace(opts, multistep="adams", iteration="functional")
    tracking_run(law, periods=1, options=nonstiff)
    adams_s, rep_a = cpu_median(lambda: tracking_run(law, periods=periods, options=nonstiff))
    return {
        "problem": name,
        "intervals": len(orbit.starts),
        "states": len(orbit.flown_indices),
        "solve_s": solve_s,
        "first_s": first,
        "gains_s": gains_s,
        "substeps": gains.substeps,
        "riccati_error": gains.riccati_error,
        "converged": gains.converged,
        "start_s": start_s,
        "flight_s": flight_s,
        "adams_s": adams_s,
        "adams_status": rep_a.flight.trajectory.status,
        "span_s": float(tr.t[-1] - tr.t[0]),
        "status": tr.status,
        "rms": rep.rms_error,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", default=["kite_flex/pumping_cycle", "kite_flex/ap2_pumping"])
    ap.add_argument("--folder", action="append", default=[], help="PROBLEM=DIR: use a saved solution")
    ap.add_argument("--periods", type=int, default=3)
    args = ap.parse_args()
    folders = dict(f.split("=", 1) for f in args.folder)
    print(
        f"{'problem':<24} {'N':>4} {'nx':>3} {'solve s':>8} {'first s':>8} {'gains s':>8} {'substeps':>8} "
        f"{'start s':>8} {'flight s':>9} {'span s':>7} {'real time x':>11} {'Adams x':>8}  status"
    )
    for name in args.problems:
        f = folders.get(name)
        r = bench(name, Path(f) if f else None, args.periods)
        print(
            f"{name:<24} {r['intervals']:>4} {r['states']:>3} {r['solve_s']:>8.1f} {r['first_s']:>8.2f} "
            f"{r['gains_s']:>8.3f} {r['substeps']:>8} {r['start_s']:>8.3f} {r['flight_s']:>9.3f} "
            f"{r['span_s']:>7.1f} {r['span_s'] / r['flight_s']:>11.0f} {r['span_s'] / r['adams_s']:>8.0f}  "
            f"{r['status']} (Adams: {r['adams_status']}), "
            f"P periodic: {r['converged']}, transition error {r['riccati_error']:.1e}, RMS {r['rms']:.1e}",
            flush=True,
        )
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
