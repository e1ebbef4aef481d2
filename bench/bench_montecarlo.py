"""Monte-Carlo flights of a saved optimal law: serial against a 2-worker Dask LocalCluster.

Run:  python bench/bench_montecarlo.py [--folder DIR] [--runs N] [--periods M] [--workers W]
      (needs ``pip install -e ".[distributed]"``)

Without ``--folder`` the point-mass traction loop (``point_mass/traction_loop``) is
solved first and saved as ``laksa-ocp optimize --out`` saves it. The study flies
``--runs`` runs (default 200) of ``--periods`` periods (default 2) with TV-LQR feedback,
the wind speed ~ normal(10, 1.5) m/s and the drag coefficient ~ uniform(0.03, 0.08).
Printed (wall-clock seconds: the figure a parallel run changes):

* ``serial s``: the flights in this process;
* ``parallel s``: on ``--workers`` single-threaded worker processes, from sending the
  flight kernel to the last result (the cluster's start is printed apart, it is paid
  once per session and not per study); speed-up = serial / parallel (target >= 1.7 on
  2 workers and 2 free cores);
* what reaches the workers: the pickled flight kernel's size and unpickling time,
  against rebuilding it from the folder (reading the law, the gains and building the
  CasADi functions), which a worker would otherwise pay;
* whether both paths gave the same table (they must: same draws, same functions);
* the CPU time the tasks took on each worker (a second parallel run, each task timing
  itself): their sum against the serial CPU shows what the parallel path adds, and
  serial CPU / the busiest worker's CPU is the speed-up two free cores would give.

Also the CPU time (user + sys) of this process for the serial flights; the per-task CPU
times are those of the thread that runs the task (``time.thread_time``). The machine's
load matters: on shared cores the speed-up falls below what two free cores give.
"""

from __future__ import annotations

import argparse
import os
import pickle
import tempfile
import time
from pathlib import Path


def timed_runs(kernel, spec, runs):
    """One task: its runs, with the CPU time of the task's thread (not the worker's
    communication threads) and the worker's process id."""
    from laksa_ocp.ocp.montecarlo import fly_runs

    c0 = time.thread_time()
    out = fly_runs(kernel, spec, runs)
    return time.thread_time() - c0, os.getpid(), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--folder", type=Path, help="solution folder (default: solve point_mass/traction_loop)")
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--periods", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    import laksa_ocp as lk
    from laksa_ocp.ocp.flight import FlightOptions
    from laksa_ocp.ocp.montecarlo import (
        FlightKernel,
        MonteCarloSpec,
        load_law,
        parse_distribution,
        run_montecarlo,
    )
    from laksa_ocp.parallel import map_chunks

    folder = args.folder
    if folder is None:
        sol = lk.load_problem("point_mass/traction_loop").solve()
        folder = Path(tempfile.mkdtemp(prefix="montecarlo_bench_")) / "law"
        sol.save(folder)
    prob, law = load_law(folder, "lqr")  # builds and saves the gains once
    opts = FlightOptions(rtol=prob.sim_options.rtol, atol=prob.sim_options.atol)

    t0 = time.perf_counter()
    _, law2 = load_law(folder, "lqr")
    kernel = FlightKernel.build(law2, periods=args.periods, options=opts)
    rebuild_s = time.perf_counter() - t0
    blob = pickle.dumps(kernel, protocol=pickle.HIGHEST_PROTOCOL)
    t0 = time.perf_counter()
    pickle.loads(blob)
    unpickle_s = time.perf_counter() - t0

    specs = {s.name: s for s in prob.parameters.specs}
    dists = tuple(
        parse_distribution(t, specs)
        for t in ("environment.wind_speed=normal:10,1.5", "aero.drag_coefficient=uniform:0.03,0.08")
    )
    spec = MonteCarloSpec(dists, args.runs, seed=1)
    print(
        f"{prob.name}: {args.runs} runs of {args.periods} period(s), TV-LQR feedback; "
        f"{os.cpu_count()} cores on this machine, load average {os.getloadavg()[0]:.2f}"
    )
    c0, t0 = time.process_time(), time.thread_time()
    serial = run_montecarlo(kernel, spec)
    cpu, cpu_thread = time.process_time() - c0, time.thread_time() - t0
    print(
        f"  serial     {serial.wall_s:8.2f} s wall ({cpu:.2f} s CPU, {1e3 * cpu / args.runs:.1f} ms per run)"
    )
    par = run_montecarlo(kernel, spec, workers=args.workers)
    print(
        f"  parallel   {par.wall_s:8.2f} s wall on {par.workers} workers "
        f"(cluster started in {par.payload['cluster_start_s']:.2f} s, not counted)"
    )
    print(f"  speed-up   {serial.wall_s / par.wall_s:8.2f} x (target >= 1.7 x on 2 workers)")
    print(
        f"  kernel to the workers: {len(blob) / 1e3:.0f} kB pickled, unpickled in {1e3 * unpickle_s:.1f} ms "
        f"(rebuilding it from the folder: {1e3 * rebuild_s:.0f} ms)"
    )
    # the same study again, each task timing its own CPU: the work each worker did
    parts, _, _ = map_chunks(timed_runs, kernel, list(range(args.runs)), spec, workers=args.workers)
    per_worker: dict[int, float] = {}
    for cpu_s, pid, _ in parts:
        per_worker[pid] = per_worker.get(pid, 0.0) + cpu_s
    busiest = max(per_worker.values())
    print(
        f"  CPU in the tasks: {', '.join(f'{v:.2f}' for v in per_worker.values())} s per worker "
        f"(sum {sum(per_worker.values()):.2f} s against {cpu_thread:.2f} s serial, main thread); "
        f"on free cores the speed-up would be about {cpu_thread / busiest:.2f} x "
        "(serial CPU / busiest worker's CPU)"
    )
    same = [vars(r) for r in serial.runs] == [vars(r) for r in par.runs]
    print(f"  same table serial and parallel: {'yes' if same else 'NO'}; {serial.summary_text()}")
    print(f"  load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
