"""Benchmark the bundled LAKSA examples: RHS evaluations per second, simulation wall
time and real-time factor, equilibrium + eigenvalue time.

Run:  python bench/bench_examples.py [problem ...]   (default: every bundled problem
whose model is built by this package). Prints a table; figures depend on the machine.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import laksa_ocp as lk
from laksa_ocp.resources import bundled_problems


def rhs_rate(prob: lk.Problem, seconds: float = 1.0) -> tuple[float, float]:
    """(calls/s through the Python wrapper, evaluations/s of the compiled Function)."""
    x = prob.initial_state()
    f = prob.system.rhs
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        f(0.1, x, prob.p)
        n += 1
    py_rate = n / (time.perf_counter() - t0)
    batch = 2000
    fm = f.map(batch)
    X = np.tile(x, (batch, 1)).T
    P = np.tile(prob.p, (batch, 1)).T
    T = np.full(batch, 0.1)
    reps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fm(T, X, P)
        reps += 1
    return py_rate, reps * batch / (time.perf_counter() - t0)


def bench(name: str) -> dict:
    prob = lk.load_problem(name)
    out: dict = {"problem": name, "n_states": prob.system.n_states}
    t0 = time.perf_counter()
    _ = prob.system.rhs  # build the closed-loop functions
    out["build_s"] = time.perf_counter() - t0
    out["rhs_py_per_s"], out["rhs_batch_per_s"] = rhs_rate(prob)
    try:
        t0 = time.perf_counter()
        prob.equilibrium()
        out["equilibrium_eig_s"] = time.perf_counter() - t0
    except lk.LaksaError as exc:
        out["equilibrium_eig_s"] = float("nan")
        out["equilibrium_error"] = str(exc)
    x0 = prob.initial_state()
    t0 = time.perf_counter()
    traj = prob.simulate(x0=x0)
    wall = time.perf_counter() - t0
    out.update(
        status=traj.status,
        tau_end=float(traj.tau[-1]),
        t_end_s=float(traj.t[-1]),
        simulate_wall_s=wall,
        real_time_factor=float(traj.t[-1]) / wall,
        samples=len(traj),
    )
    return out


def main(argv: list[str]) -> None:
    names = argv or bundled_problems()
    print(
        f"{'problem':<26} {'nx':>3} {'build s':>8} {'RHS/s py':>10} {'RHS/s batch':>12} "
        f"{'trim+eig s':>10} {'span [s]':>9} {'sim wall s':>10} {'RT factor':>10}  status"
    )
    for name in names:
        r = bench(name)
        print(
            f"{r['problem']:<26} {r['n_states']:>3} {r['build_s']:>8.3f} {r['rhs_py_per_s']:>10.0f} "
            f"{r['rhs_batch_per_s']:>12.0f} {r['equilibrium_eig_s']:>10.3f} {r['t_end_s']:>9.2f} "
            f"{r['simulate_wall_s']:>10.2f} {r['real_time_factor']:>10.1f}  {r['status']}",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
