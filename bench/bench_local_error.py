"""Local error of Radau collocation on a saved optimal orbit, by degree and sub-intervals.

For the worst intervals of a solution folder written by ``laksa-ocp optimize`` (by their
interval-by-interval re-simulation mismatch), this flies each interval from its node with
its (constant) decisions by CVODES (rtol 1e-10) and solves the Radau collocation
equations of degree ``d`` on ``m`` equal sub-intervals of it (Newton, started from the
CVODES flight at the collocation points, so it converges to the collocation solution
next to the flight), and prints the relative mismatch at the interval's end (each state
divided by the largest magnitude of its physical quantity along the orbit, as the
re-simulation check does) with the state where it sits and the largest Newton residual.

It separates the order of the scheme on the model's dynamics at this orbit (the nodes
and decisions held) from the change of the optimum itself when an OCP is refined: the
column ``m = 1, d`` = the grid's degree reproduces the solution's own mismatch. Run:
``python bench/bench_local_error.py FOLDER [--intervals 5 17] [--degrees 3 5] [--splits 1 2 4 8]``
"""

from __future__ import annotations

import argparse
import time

import casadi as ca
import numpy as np

from laksa_ocp.ocp.reference import saved_orbit
from laksa_ocp.ocp.tvlqr_discrete import radau_matrix

CVODES = {"abstol": 1e-12, "reltol": 1e-10, "max_num_steps": 100000, "linear_solver": "csparse"}


def _scales(orbit, ref: np.ndarray) -> np.ndarray:
    peak = np.max(np.abs(ref), axis=0)
    kinds = [orbit.state_quantity(n) for n in orbit.state_names]
    group = {q: max(peak[i] for i, k in enumerate(kinds) if k == q) for q in set(kinds)}
    return np.array([max(group[q], 1e-12) for q in kinds])


def _collocation_step(F: ca.Function, d: int):
    """Rootfinder of the degree-``d`` Radau stage equations over one step: unknowns the
    stage states, parameters ``[x0; v; t0; h]``; returns it, the residual and the points."""
    nx, nv = F.size1_in(1), F.size1_in(2)
    c = np.array(ca.collocation_points(d, "radau"))
    a = radau_matrix(c)
    Z, par = ca.SX.sym("Z", nx * d), ca.SX.sym("par", nx + nv + 2)
    x0, v, t0, h = par[:nx], par[nx : nx + nv], par[nx + nv], par[nx + nv + 1]
    stages = [Z[j * nx : (j + 1) * nx] for j in range(d)]
    f = [F(t0 + c[j] * h, stages[j], v) for j in range(d)]
    res = ca.vertcat(*[stages[i] - x0 - h * sum(a[i, j] * f[j] for j in range(d)) for i in range(d)])
    G = ca.Function("G", [Z, par], [res])
    opts = {"abstol": 1e-12, "max_iter": 50, "error_on_fail": False}
    return ca.rootfinder("stages", "newton", G, opts), G, c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--intervals", type=int, nargs="*", help="intervals (default: the 2 worst)")
    ap.add_argument("--degrees", type=int, nargs="+", default=[3, 5])
    ap.add_argument("--splits", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    args = ap.parse_args()
    _, orbit = saved_orbit(args.folder)
    F = orbit.explicit_dynamics()
    nx = F.size1_in(1)
    x, pv, t = ca.SX.sym("x", nx), ca.SX.sym("pv", F.size1_in(2) + 1), ca.SX.sym("t")
    dae = {"x": x, "p": pv, "t": t, "ode": F(pv[-1] + t, x, pv[:-1])}
    ref = np.vstack([orbit.nodes.X[:, :, 0], orbit.nodes.XN[None]])
    V, sc = orbit.nodes.V, _scales(orbit, ref)

    def fly(x0, k, a, times):
        I = ca.integrator("fly", "cvodes", dae, a, list(times), CVODES)
        return np.asarray(I(x0=x0, p=np.append(V[k], orbit.starts[k]))["xf"]).T

    N = len(orbit.starts)
    mismatch = np.array(
        [np.max(np.abs(fly(ref[k], k, 0.0, [orbit.lengths[k]])[-1] - ref[k + 1]) / sc) for k in range(N)]
    )
    ks = args.intervals if args.intervals else list(np.argsort(-mismatch)[:2])
    steps = {d: _collocation_step(F, d) for d in args.degrees}
    print(f"{args.folder}: {N} intervals, mismatch interval by interval {mismatch.max():.2e}")
    for k in ks:
        h, t0 = float(orbit.lengths[k]), float(orbit.starts[k])
        exact = fly(ref[k], k, 0.0, [h])[-1]
        print(f"interval {k} (length {h:.4g} tau): its mismatch {mismatch[k]:.2e}")
        for d in args.degrees:
            rf, G, c = steps[d]
            cells = []
            for m in args.splits:
                t_cpu = time.process_time()
                hs, xk, worst = h / m, ref[k].copy(), 0.0
                for i in range(m):
                    start = fly(xk, k, i * hs, (i + c) * hs).ravel()
                    par = np.concatenate([xk, V[k], [t0 + i * hs, hs]])
                    Z = np.asarray(rf(start, par)).ravel()
                    worst = max(worst, float(np.max(np.abs(np.asarray(G(Z, par))))))
                    xk = Z[-nx:]
                e = np.abs(xk - exact) / sc
                name = orbit.state_names[int(np.argmax(e))]
                cells.append(
                    f"m={m}: {e.max():.1e} {name} (res {worst:.0e}, {time.process_time() - t_cpu:.1f} s)"
                )
            print(f"  degree {d}: " + "; ".join(cells), flush=True)


if __name__ == "__main__":
    main()
