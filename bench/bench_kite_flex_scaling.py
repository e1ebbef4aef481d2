"""KiteFlex cost against the number of tether rods N.

Prints, for the ground-generation kite (no rotors) and the fly-gen drone (4 rotors): the
model build time, the SX size of the explicit ODE, the cost of one numeric RHS call, and
the real-time factor (simulated seconds per wall second) of a CVODES run (rtol 1e-8) from a
straight-tether state near the N = 3 equilibrium.

Run: ``/work/venv/bin/python bench/bench_kite_flex_scaling.py [N ...]``
"""

from __future__ import annotations

import sys
import time

import numpy as np

from laksa_ocp.dynamics.kite_flex import kite_flex
from laksa_ocp.inputs.parameters import load_parameters
from laksa_ocp.resources import model_file
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System


def bench(n_rods: int, rotors: int, params: str, tau_end: float = 0.2) -> dict[str, float]:
    t0 = time.perf_counter()
    model = kite_flex(n_rods=n_rods, rotors=rotors)
    build = time.perf_counter() - t0
    p = load_parameters(model_file("kite_flex", params), model.parameters).vector()
    y = np.zeros(model.n_states)
    y[:n_rods] = np.linspace(1.03, 1.17, n_rods) if rotors == 0 else np.linspace(0.55, 0.70, n_rods)
    y[2 * n_rods] = 0.108 if rotors == 0 else 0.376
    if rotors:
        y[-rotors:] = 2026.86
    u = model.control_vector(None, p)
    model.rhs(0.0, y, u, p)
    n = 200
    t0 = time.perf_counter()
    for _ in range(n):
        model.rhs(0.0, y, u, p)
    rhs_us = (time.perf_counter() - t0) / n * 1e6
    T = model.reference_scales(p)[1]
    t0 = time.perf_counter()
    traj = simulate(
        System(model), p, y, np.linspace(0.0, tau_end, 21), SimulationOptions(rtol=1e-8, atol=1e-10)
    )
    wall = time.perf_counter() - t0
    return {
        "states": model.n_states,
        "build_s": build,
        "ode_nodes": model.ode.n_instructions(),
        "rhs_us": rhs_us,
        "rtf": tau_end * T / wall,
        "status": traj.status,
    }


def main(argv: list[str]) -> None:
    sizes = [int(a) for a in argv] or [1, 3, 10, 20]
    print(
        f"{'case':<10} {'N':>3} {'states':>6} {'build [s]':>10} {'ODE instr.':>11} "
        f"{'RHS [us]':>9} {'real-time x':>12}"
    )
    for label, rotors, params in (("ground", 0, "ground_gen"), ("fly-gen", 4, "fly_gen")):
        for n in sizes:
            r = bench(n, rotors, params)
            print(
                f"{label:<10} {n:>3} {r['states']:>6} {r['build_s']:>10.2f} {r['ode_nodes']:>11} "
                f"{r['rhs_us']:>9.1f} {r['rtf']:>12.1f}  {r['status']}"
            )


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main(sys.argv[1:])
    print_peak_memory()
