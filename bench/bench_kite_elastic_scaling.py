"""How KiteElastic costs grow with the number of kites (LAKSA's train: 2 tethers per kite,
3 lumped masses each, 48 states per kite).

For 1, 2, 5, 10 and 20 kites it prints: one RHS evaluation, one sparse AD Jacobian
evaluation, the equilibrium (LAKSA's unknowns, then the full Newton), the eigenvalues
(mirror-split, and the full 48N x 48N problem for comparison), and the simulation of LAKSA's
example run (equilibrium + the fixed 1e-3 perturbation, tau = 0..20, CVODES BDF with sparse
LU, rtol 1e-6) as simulated seconds per wall second; then the growth exponent ``a`` of a
least-squares fit ``cost ~ N**a``.

Run:  python bench/bench_kite_elastic_scaling.py [N ...]

Dense LAPACK calls are timed single-threaded (``OPENBLAS_NUM_THREADS=1`` unless already set):
on a shared two-core machine the threaded eigen-solver is several times slower.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402
import time  # noqa: E402

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
from timing import per_call  # noqa: E402

import laksa_ocp as lk  # noqa: E402
from laksa_ocp.dynamics.kite_elastic import kite_elastic  # noqa: E402
from laksa_ocp.dynamics.kite_elastic_config import laksa_train  # noqa: E402
from laksa_ocp.dynamics.kite_elastic_modes import natural_modes  # noqa: E402
from laksa_ocp.simulate import SimulationOptions, simulate  # noqa: E402
from laksa_ocp.stability import jacobians  # noqa: E402
from laksa_ocp.system import System  # noqa: E402
from laksa_ocp.trim import trim  # noqa: E402


def timed(f):
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


def bench(n_kites: int) -> dict:
    t0 = time.perf_counter()
    cfg = laksa_train(n_kites)
    model = kite_elastic(configuration_object=cfg)
    build = time.perf_counter() - t0
    p = cfg.parameter_set().vector()
    u = model.control_vector(None, p)
    r, t_eq = timed(lambda: trim(model, p, u))
    y = r.y
    # RHS and sparse Jacobian as compiled CasADi functions (numeric DM in, DM out)
    ys = ca.SX.sym("y", model.n_states)
    g = model.ode(0.0, ys, u, p)
    rhs = ca.Function("rhs", [ys], [g])
    jac = ca.Function("rhs_jacobian", [ys], [ca.jacobian(g, ys)])
    yd = ca.DM(y)
    t_rhs = per_call(lambda: rhs(yd))
    t_jac = per_call(lambda: jac(yd))
    nnz = jac.sparsity_out(0).nnz()
    (A, _), t_lin = timed(lambda: jacobians(model, 0.0, y, u, p))
    _, t_eig_split = timed(lambda: natural_modes(model, A, p))
    _, t_eig_full = timed(lambda: np.linalg.eigvals(A))
    n = model.n_states
    pert = 0.001 * np.mod(np.arange(1, n + 1) * 0.6180339887498949, 1.0)
    tau = np.arange(0.0, 20.0 + 1e-9, 0.5)
    opts = SimulationOptions(rtol=1e-6, atol=1e-9)
    tr, t_sim = timed(lambda: simulate(System(model), p, y + pert, tau, opts))
    T = model.reference_scales(p)[1]
    return {
        "N": n_kites,
        "states": n,
        "build_s": build,
        "rhs_us": 1e6 * t_rhs,
        "jac_us": 1e6 * t_jac,
        "jac_nnz": nnz,
        "equilibrium_s": t_eq,
        "linearise_s": t_lin,
        "eig_split_s": t_eig_split,
        "eig_full_s": t_eig_full,
        "sim_status": tr.status,
        "sim_wall_s": t_sim,
        "sim_speed": (tr.tau[-1] - tr.tau[0]) * T / t_sim,
    }


def exponent(ns: list[int], values: list[float]) -> float:
    return float(np.polyfit(np.log(ns), np.log(values), 1)[0])


def main(argv: list[str]) -> None:
    ns = [int(a) for a in argv] or [1, 2, 5, 10, 20]
    threads = os.environ["OPENBLAS_NUM_THREADS"]
    print(f"KiteElastic scaling (laksa-ocp {lk.__version__}, OPENBLAS_NUM_THREADS={threads})")
    head = (
        f"{'N':>3} {'states':>6} {'build s':>8} {'RHS us':>8} {'Jac us':>8} {'Jac nnz':>8} {'equil s':>8} "
        f"{'lin s':>7} {'eig(split) s':>12} {'eig(full) s':>11} {'sim wall s':>10} {'sim s/wall s':>12}"
    )
    print(head)
    print("-" * len(head))
    rows = []
    for n in ns:
        r = bench(n)
        rows.append(r)
        print(
            f"{r['N']:>3} {r['states']:>6} {r['build_s']:>8.3f} {r['rhs_us']:>8.1f} {r['jac_us']:>8.1f} "
            f"{r['jac_nnz']:>8d} {r['equilibrium_s']:>8.3f} {r['linearise_s']:>7.3f} "
            f"{r['eig_split_s']:>12.3f} {r['eig_full_s']:>11.3f} "
            f"{r['sim_wall_s']:>10.3f} {r['sim_speed']:>12.1f}"
            + ("" if r["sim_status"] == "completed" else f"  ({r['sim_status']})"),
            flush=True,
        )
    if len(rows) >= 3:
        ks = [r["N"] for r in rows]
        print("growth exponent a in cost ~ N**a (least squares over all N):")
        for key, label in (
            ("rhs_us", "RHS"),
            ("jac_us", "Jacobian"),
            ("equilibrium_s", "equilibrium"),
            ("eig_split_s", "eigen (split)"),
            ("eig_full_s", "eigen (full)"),
            ("sim_wall_s", "simulation wall time"),
        ):
            print(f"  {label:<22s} {exponent(ks, [r[key] for r in rows]):5.2f}")
    print("LAKSA (Octave, 10 kites): equilibrium 213 s CPU, 480x480 Jacobian 48 s CPU, one RHS 45 ms CPU;")
    print("its ode15s run of this example did not get past t = 6e-8.")


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main(sys.argv[1:])
    print_peak_memory()
