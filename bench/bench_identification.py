"""Identification benchmark: 6 aerodynamic coefficients of KiteSurf from a 20 s flight
sampled at 50 Hz.

The flight is LAKSA's closed-loop steering (bundled problem ``kite_surf/steering``)
simulated with the bundled coefficients; noise of 0.5 deg is added to the three Euler
angles, 2 % to the trailing-line tensions and 0.1 m to the lateral position (seed 11).
The estimator is told 0.6 deg, 2.5 % and 0.12 m, starts 30 % off and fits the six
lateral coefficients. Printed: the CPU time of the identification (this process, the
data generation excluded), the IPOPT solves, and each estimate against the value the
data were made with.

    python bench/bench_identification.py [--repeat N] [--degree D] [--interval S] [--compile]
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import laksa_ocp as lk
from laksa_ocp.flight_data import FlightData
from laksa_ocp.identification import IdentificationOptions

FREE = ["aero.Cybeta", "aero.Clbeta", "aero.Clp", "aero.Cnbeta", "aero.Cnr", "aero.Cndelta_t"]
SIGNALS = [
    "euler_angles[0]",
    "euler_angles[1]",
    "euler_angles[2]",
    "tension_B+",
    "tension_B-",
    "position_G[1]",
]
NOISE_MADE = {"euler_angles": "0.5 deg", "tension_B+": "2%", "tension_B-": "2%", "position_G[1]": 0.1}
NOISE_TOLD = {"euler_angles": "0.6 deg", "tension_B+": "2.5%", "tension_B-": "2.5%", "position_G[1]": 0.12}
OFF = [1.3, 0.7, 1.3, 0.7, 1.3, 0.7]


def flight(duration: float = 20.0, rate: float = 50.0) -> tuple[FlightData, dict[str, float]]:
    truth = lk.load_problem("kite_surf/steering")
    T = truth.time_scale
    traj = truth.simulate(end=duration / T, step=1.0 / rate / T)
    data = FlightData.from_trajectory(traj).with_noise(NOISE_MADE, seed=11)
    return data, {k: truth.parameters[k] for k in FREE}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="identifications to run (median CPU printed)")
    ap.add_argument("--degree", type=int, default=IdentificationOptions().degree)
    ap.add_argument("--interval", type=float, default=IdentificationOptions().interval)
    ap.add_argument(
        "--window", type=float, default=IdentificationOptions().initial_window, help="first window [s]"
    )
    ap.add_argument(
        "--growth", type=float, default=IdentificationOptions().window_growth, help="window growth"
    )
    ap.add_argument("--hessian", default=IdentificationOptions().hessian)
    ap.add_argument(
        "--compile",
        action="store_true",
        help="compile the derivative kernels to C (cached under $LAKSA_OCP_CACHE; the compiler's CPU "
        "is a child process's: measure with /usr/bin/time on an empty cache)",
    )
    args = ap.parse_args()
    data, true = flight()
    print(
        f"KiteSurf steering flight: {data.duration:.1f} s at {1 / np.median(np.diff(data.time)):.0f} Hz, "
        f"{len(data)} samples; measured {', '.join(SIGNALS)}"
    )
    options = IdentificationOptions(
        degree=args.degree,
        interval=args.interval,
        initial_window=args.window,
        window_growth=args.growth,
        hessian=args.hessian,
        compile=args.compile,
    )
    cpu = []
    for _ in range(args.repeat):
        prob = lk.load_problem("kite_surf/steering")
        prob.parameters = prob.parameters.replace(
            {k: prob.parameters[k] * f for k, f in zip(FREE, OFF, strict=True)}
        )
        t0 = time.process_time()
        res = prob.identify(data, FREE, SIGNALS, noise=NOISE_TOLD, options=options)
        cpu.append(time.process_time() - t0)
    print(res.summary())
    print("  after the solves: " + ", ".join(f"{k} {v:.2f} s" for k, v in res.timings.items()))
    for s in res.stages:
        print(
            f"  window {s.duration:5.1f} s: {s.intervals:4d} intervals, {s.iterations:3d} iterations, "
            f"{s.status}, CPU guess {s.cpu['guess']:.2f} s, build {s.cpu['build']:.2f} s, "
            f"solve {s.cpu['solve']:.2f} s (Hessian {s.cpu['hessian']:.2f} s, "
            f"Jacobian {s.cpu['jacobian']:.2f} s)"
        )
    print("  estimate against the value the data were made with:")
    for j, n in enumerate(FREE):
        z = (res.estimate[j] - true[n]) / res.std[j]
        print(
            f"    {n:<16s} {res.estimate[j]:+.5f} +- {res.std[j]:.2e}  "
            f"(made with {true[n]:+.5f}: {z:+.2f} sigma)"
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"identification of {len(FREE)} coefficients from {data.duration:.0f} s at 50 Hz: "
        f"{np.median(cpu):.1f} s CPU (median of {len(cpu)}; degree {args.degree}, "
        f"interval {args.interval} s), peak RSS {peak:.0f} MB"
    )


if __name__ == "__main__":
    main()
