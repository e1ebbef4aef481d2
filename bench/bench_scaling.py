"""Growth of the cost with the size of the model: KiteFlex with 1-20 tether rods and
KiteElastic trains of 1-10 kites, compiled.

Run:  python bench/bench_scaling.py [--rods 1,2,...] [--kites 1,2,...] [--plot FILE]
      [--multistep bdf|adams]

For each size it prints the number of states, the first build's compile time (wall
seconds of the compiler and its CPU seconds, 0 when the objects are already cached; the
wall time of a loaded machine can be several times the CPU time), one right-hand side
evaluation (CPU microseconds, from a batched compiled loop over 2000 states), one exact
Jacobian evaluation (the trim kernel; interpreted where the group is too large to
compile), and the real-time factor (simulated seconds per CPU second) of a CVODES run
(rtol 1e-8, BDF or ``--multistep adams``) from a state near equilibrium, every output
included. Then the exponent ``a`` of a least-squares fit ``cost ~ size**a`` for each
column, and a log-log plot of the three costs (default ``bench/scaling.png``). CPU
figures: ``time.process_time``.
"""

from __future__ import annotations

import argparse
import io
import os
import re
import resource
import sys
import time
from contextlib import redirect_stderr
from pathlib import Path

import numpy as np
from timing import per_call

HERE = Path(__file__).parent


def per_call_cpu(f, seconds: float = 0.3) -> float:
    """Mean CPU seconds of ``f()`` over at least ``seconds``."""
    return per_call(f, seconds, time.process_time)


def _compile_seconds(text: str) -> tuple[float, float]:
    """Sums of the compile times the library printed (``... in X s (Y s CPU) with cc
    ...``): wall and compiler CPU seconds."""
    wall = cpu = 0.0
    for line in text.splitlines():
        found = re.search(r" in ([0-9.]+) s \(([0-9.]+) s CPU\) with ", line)
        if line.startswith("laksa-ocp: compiled") and found:
            wall += float(found.group(1))
            cpu += float(found.group(2))
        elif line.startswith("laksa-ocp:"):
            print("   ", line, file=sys.stderr)
    return wall, cpu


def measure(model, p: np.ndarray, y0: np.ndarray, tau_end: float, multistep: str = "bdf") -> dict:
    import casadi as ca

    from laksa_ocp.native import BufferedCall, compile_group
    from laksa_ocp.point_kernels import point_kernels
    from laksa_ocp.simulate import SimulationOptions, simulate
    from laksa_ocp.system import System

    u = model.control_vector(None, p)
    log = io.StringIO()
    with redirect_stderr(log):
        t, y, pp = ca.SX.sym("t"), ca.SX.sym("y", model.n_states), ca.SX.sym("p", model.n_parameters)
        ode = ca.densify(model.ode(t, y, ca.DM(u), pp))
        rhs = ca.Function("scaling_rhs", [t, y, pp], [ode], {"cse": True})  # as the integrator's
        group = compile_group([rhs], label=f"{model.name}_scaling_rhs", batched={"scaling_rhs": [2]})
        kernels = point_kernels(model)
        system = System(model)
        system.kernels()
        y_opts = SimulationOptions(rtol=1e-8, atol=1e-10, linear_multistep=multistep)
        grid = np.linspace(0.0, tau_end, 21)
        simulate(system, p, y0, grid, y_opts)  # build and compile first
    wall, cpu = _compile_seconds(log.getvalue())
    out = {"states": model.n_states, "compile_s": wall, "compile_cpu_s": cpu}
    n = 2000
    Y = np.tile(y0, (n, 1))
    tt = np.zeros(n)
    loop = group.batched.get("scaling_rhs")
    if loop is not None:
        out["rhs_us"] = per_call_cpu(lambda: loop(n, tt, Y, p)) / n * 1e6
    else:
        out["rhs_us"] = per_call_cpu(lambda: rhs(0.0, y0, p)) * 1e6
    jac = BufferedCall(kernels.jacobian, kernels.jacobian.name_in(), [kernels.jacobian.name_out(0)])
    out["jac_us"] = per_call_cpu(lambda: jac(y=y0, u=u, p=p)) * 1e6
    out["jac_compiled"] = kernels.compiled
    c0 = time.process_time()
    traj = simulate(system, p, y0, grid, y_opts)
    cpu = time.process_time() - c0
    out["rtf"] = float(traj.t[-1] - traj.t[0]) / cpu
    out["status"] = traj.status
    return out


def kite_flex_case(n_rods: int) -> tuple:
    from laksa_ocp.dynamics.kite_flex import kite_flex
    from laksa_ocp.inputs.parameters import load_parameters
    from laksa_ocp.resources import model_file

    model = kite_flex(n_rods=n_rods, rotors=0)
    p = load_parameters(model_file("kite_flex", "ground_gen"), model.parameters).vector()
    y = np.zeros(model.n_states)
    y[:n_rods] = np.linspace(1.03, 1.17, n_rods)  # a straight tether near the N = 3 trim
    y[2 * n_rods] = 0.108
    return model, p, y, 0.2


def kite_elastic_case(n_kites: int) -> tuple:
    from laksa_ocp.dynamics.kite_elastic import kite_elastic
    from laksa_ocp.dynamics.kite_elastic_config import laksa_train
    from laksa_ocp.trim import trim

    cfg = laksa_train(n_kites)
    model = kite_elastic(configuration_object=cfg)
    p = cfg.parameter_set().vector()
    y = trim(model, p, model.control_vector(None, p)).y  # LAKSA's train at rest
    pert = 0.001 * np.mod(np.arange(1, model.n_states + 1) * 0.6180339887498949, 1.0)
    return model, p, y + pert, 0.5


def fit(sizes: list[int], values: list[float]) -> float:
    ok = [(s, v) for s, v in zip(sizes, values, strict=True) if v > 0 and np.isfinite(v)]
    if len(ok) < 2:
        return float("nan")
    x, y = np.log([s for s, _ in ok]), np.log([v for _, v in ok])
    return float(np.polyfit(x, y, 1)[0])


def run(label: str, sizes: list[int], make, unit: str, multistep: str = "bdf") -> dict:
    print(f"\n{label}:")
    head = f"{unit:>6} {'states':>6} {'compile s':>9} {'cc CPU s':>8} {'RHS us':>10} "
    head += f"{'Jacobian us':>12} {'real time x':>11}"
    print(head + "  status")
    rows = []
    for n in sizes:
        r = measure(*make(n), multistep=multistep)
        rows.append(r)
        jac = f"{r['jac_us']:>12.1f}" + ("" if r["jac_compiled"] else "*")
        print(
            f"{n:>6} {r['states']:>6} {r['compile_s']:>9.1f} {r['compile_cpu_s']:>8.1f} "
            f"{r['rhs_us']:>10.2f} {jac} "
            f"{r['rtf']:>11.1f}  {r['status']}",
            flush=True,
        )
    exps = {
        "RHS": fit(sizes, [r["rhs_us"] for r in rows]),
        "Jacobian": fit(sizes, [r["jac_us"] for r in rows]),
        "simulation": fit(sizes, [1.0 / r["rtf"] for r in rows]),
    }
    print("fitted exponents a (cost ~ size**a): " + ", ".join(f"{k} {v:.2f}" for k, v in exps.items()))
    if not all(r["jac_compiled"] for r in rows):
        print("(* Jacobian interpreted: its group was too large to compile quickly)")
    return {"sizes": sizes, "rows": rows, "exponents": exps}


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.5 * len(results), 4.2), squeeze=False)
    for ax, (label, res) in zip(axes[0], results.items(), strict=True):
        s = res["sizes"]
        for key, name, scale in (("rhs_us", "RHS [us]", 1.0), ("jac_us", "Jacobian [us]", 1.0)):
            ax.loglog(s, [r[key] * scale for r in res["rows"]], "o-", label=name)
        ax.loglog(s, [1e6 / r["rtf"] for r in res["rows"]], "s-", label="CPU us per simulated s")
        ex = res["exponents"]
        ax.set_title(f"{label}: a = {ex['RHS']:.2f} / {ex['Jacobian']:.2f} / {ex['simulation']:.2f}")
        ax.set_xlabel(label.split()[-1])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"\nplot written to {path}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rods", default="1,2,3,5,8,12,16,20")
    ap.add_argument("--kites", default="1,2,3,5,7,10")
    ap.add_argument("--plot", default=str(HERE / "scaling.png"))
    ap.add_argument(
        "--multistep", choices=("bdf", "adams"), default="bdf", help="CVODES method of the real-time column"
    )
    args = ap.parse_args()
    os.environ.setdefault("LAKSA_OCP_COMPILE", "1")
    results = {}
    rods = [int(v) for v in args.rods.split(",") if v]
    kites = [int(v) for v in args.kites.split(",") if v]
    if rods:
        results["KiteFlex ground-gen, rods"] = run(
            "KiteFlex ground-gen", rods, kite_flex_case, "rods", args.multistep
        )
    if kites:
        results["KiteElastic train, kites"] = run(
            "KiteElastic train", kites, kite_elastic_case, "kites", args.multistep
        )
    if results:
        plot(results, Path(args.plot))
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
