"""Which part of LAKSA's disturbance makes a TV-LQR-tracked orbit fail, and how.

For one bundled optimal-control problem (default ``kite_flex/crosswind_pumping``) the
OCP is solved on its declared grid (or read with ``--folder``), its periodic TV-LQR
built, and the tracked orbit flown for ``--periods`` periods on the nominal plant and
on plants with each part of the disturbance of the NMPC bench alone and combined: the
shear of the ``shear_gust`` wind (no gust), the gust (no shear), a 10 % larger lift
slope (``aero.Czalpha`` x 1.1), then the pairs and all three. The shear's reference
height is ``--reference-height`` (default the cycle's mean altitude, where the shear
factor is about 1; LAKSA's 10 m makes the wind at 200 m half as strong again).

Each row gives how the flight ended, the periods flown, the RMS and largest relative
deviation from the orbit, the mean objective against the optimum, the lowest ground
tension and altitude, the fastest reel-out (where the model has them), the states
furthest off the orbit at the end (relative to their scales) and the CPU time.

With ``--replan`` the orbit is also re-planned in the plant's shear profile
(:func:`laksa_ocp.ocp.mpc_replan.replan_in_shear`: the gust and the lift-slope error
left out, as no controller knows them) and its TV-LQR flown on the plants that contain
the shear.

Run: ``python bench/bench_disturbance.py [--problem P] [--folder F] [--periods M]
[--reference-height H] [--replan]``. Times are CPU seconds of this process.
"""

from __future__ import annotations

import argparse
import time
import types

import numpy as np

import laksa_ocp as lk
from laksa_ocp.ocp import load_solution
from laksa_ocp.ocp.flight import FlightOptions, orbit_multipliers, tracking_run
from laksa_ocp.ocp.mpc_replan import GUST, SHEAR, replan_in_shear, wind_along_orbit
from laksa_ocp.ocp.optimal_law import OptimalControlLaw
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.tvlqr import LqrOptions, periodic_lqr

LIFT = {"aero.Czalpha": 1.1}
REFERENCE_HEIGHT = "environment.reference_height"
#: plant tolerances of the NMPC bench; at most 20000 steps per interval, so that a
#: flight that has lost the orbit stops in seconds rather than grinding on
PLANT = FlightOptions(rtol=1e-7, atol=1e-9, max_steps=20_000)


def plants(h0: float) -> dict[str, dict]:
    """The disturbances flown, by name (keywords of ``tracking_run``)."""
    ref = {REFERENCE_HEIGHT: h0}
    wind = "shear_gust"
    return {
        "nominal": {},
        "lift": {"parameter_factors": LIFT},
        "shear": {"wind": wind, "parameters": {**ref, GUST: 0.0}},
        "gust": {"wind": wind, "parameters": {**ref, SHEAR: 0.0}},
        "shear+lift": {"wind": wind, "parameters": {**ref, GUST: 0.0}, "parameter_factors": LIFT},
        "gust+lift": {"wind": wind, "parameters": {**ref, SHEAR: 0.0}, "parameter_factors": LIFT},
        "shear+gust": {"wind": wind, "parameters": ref},
        "all": {"wind": wind, "parameters": ref, "parameter_factors": LIFT},
    }


def replanned_plants(gust: float) -> dict[str, dict]:
    """The plants containing the shear, for an orbit planned in it (its model flies the
    ``shear_gust`` wind without gust)."""
    return {
        "shear": {},
        "shear+lift": {"parameter_factors": LIFT},
        "shear+gust": {"parameters": {GUST: gust}},
        "all": {"parameters": {GUST: gust}, "parameter_factors": LIFT},
    }


def signal_range(traj, name: str, pick) -> str:
    return f"{pick(np.asarray(traj[name], float)):.4g}" if name in traj.signals else "-"


def fly(law: OptimalControlLaw, label: str, periods: float, plant: dict) -> None:
    orbit = law.orbit
    c0 = time.process_time()
    rep = tracking_run(law, periods=periods, options=PLANT, **plant)
    cpu = time.process_time() - c0
    tr = rep.flight.trajectory
    dev = (tr.y[-1] - orbit.x.values(tr.tau[-1:])[0, orbit.flown_indices]) / orbit.state_scales()
    worst = ", ".join(f"{orbit.flown_names[j]} {dev[j]:+.2f}" for j in np.argsort(-np.abs(dev))[:3])
    print(
        f"{label:12s} {tr.status:18s} {rep.periods:6.2f} {rep.rms_error:8.3g} {rep.max_error:8.3g} "
        f"{100 * (rep.mean_objective / rep.ocp_objective - 1):+8.1f} % "
        f"{signal_range(tr, 'tension_ground', np.min):>8s} {signal_range(tr, 'altitude', np.min):>7s} "
        f"{signal_range(tr, 'reel_speed', np.max):>6s} {cpu:6.1f}   {worst}",
        flush=True,
    )


def header() -> None:
    print(
        f"{'plant':12s} {'end':18s} {'period':>6s} {'RMS dev':>8s} {'max dev':>8s} {'obj vs OCP':>10s} "
        f"{'T min N':>8s} {'h min m':>7s} {'reel+':>6s} {'CPU s':>6s}   states furthest off at the end"
    )


def tracked(orbit: OptimalOrbit, label: str) -> OptimalControlLaw:
    c0 = time.process_time()
    gains = periodic_lqr(orbit, LqrOptions())
    law = OptimalControlLaw(orbit, gains)
    mu = np.max(np.abs(orbit_multipliers(law).multipliers))
    T = orbit.period * orbit.time_scale
    print(
        f"{label}: objective {orbit.objective:.6g}, period {T:.3f} s; TV-LQR (default weights) "
        f"converged {gains.converged}, closed-loop max |Floquet multiplier| {mu:.3g} "
        f"({time.process_time() - c0:.1f} s CPU)"
    )
    return law


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default="kite_flex/crosswind_pumping")
    ap.add_argument("--folder", default=None, help="declared-grid solution folder (default: solve now)")
    ap.add_argument("--periods", type=float, default=2)
    ap.add_argument("--reference-height", type=float, default=None, help="shear reference height [m]")
    ap.add_argument("--replan", action="store_true", help="also fly the orbit re-planned in the shear")
    args = ap.parse_args()
    prob = lk.load_problem(args.problem)
    c0 = time.process_time()
    if args.folder:
        saved = load_solution(args.folder)
        orbit = OptimalOrbit.from_saved(saved, prob)
        # what the re-plan reads of a solution: its grid and its nodes
        grid = types.SimpleNamespace(spec=prob.ocp.spec)
        sol = types.SimpleNamespace(transcription=grid, nodes=saved.nodes)
        print(f"solution read from {args.folder}")
    else:
        sol = prob.solve(refine=0)
        print(f"OCP solve {time.process_time() - c0:.1f} s CPU: {sol.status}, objective {sol.objective:.6g}")
        orbit = OptimalOrbit.from_solution(sol)
    h0 = args.reference_height if args.reference_height is not None else wind_along_orbit(orbit).altitude_mean
    print(f"shear_gust along the orbit: {wind_along_orbit(orbit, {REFERENCE_HEIGHT: h0}).summary()}")
    law = tracked(orbit, prob.name)
    print(f"\n{args.periods:g} periods, plant tolerances rtol {PLANT.rtol:g}\n")
    header()
    for label, plant in plants(h0).items():
        fly(law, label, args.periods, plant)
    if args.replan:
        rp = replan_in_shear(prob, sol, parameters={REFERENCE_HEIGHT: h0})
        steps = ", ".join(f"{a:.3g}: {s}" for a, s in rp.steps)
        print(f"\nre-planned in the shear ({rp.cpu_s:.1f} s CPU; exponent steps {steps})")
        if not rp.success:
            return
        new = OptimalOrbit.from_solution(rp.solution)
        law_rp = tracked(new, "re-planned")
        header()
        for label, plant in replanned_plants(float(prob.parameters[GUST])).items():
            fly(law_rp, label, args.periods, plant)


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
