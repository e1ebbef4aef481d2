"""Command-line pieces that fly a saved optimal-control solution.

``laksa-ocp simulate <problem> --law <solution folder> [--feedback lqr|mpc] [--periods M]``
replays the optimal law (open loop, with periodic TV-LQR feedback, or tracked by the
NMPC of :mod:`laksa_ocp.cli_mpc`) on the problem's
model; ``--set`` and ``--wind`` then change the plant only (the controller keeps the
nominal model the solution was computed with). ``laksa-ocp floquet <solution folder>``
prints the Floquet multipliers of the optimal orbit, open and closed loop.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from . import checks
from .cli_common import apply_sets, print_warnings, trajectory_summary, write_trajectory_run
from .cli_mpc import add_mpc_arguments, check_mpc_arguments, peak_limits
from .exceptions import LaksaError
from .mechanics.wind import WIND_TYPES
from .ocp.flight import FlightOptions, orbit_multipliers, tracking_run
from .ocp.optimal_law import OptimalControlLaw, decision_limits
from .ocp.reference import saved_orbit
from .ocp.tvlqr import LqrOptions, gains_for_folder
from .output import StagedFolder, check_output_file, check_output_folder, write_json

FEEDBACKS = ("none", "lqr", "mpc")


def add_law_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``simulate`` that fly a saved optimal law."""
    g = p.add_argument_group("flying a saved optimal law")
    g.add_argument("--law", metavar="FOLDER", help="solution folder written by `laksa-ocp optimize`")
    g.add_argument(
        "--feedback",
        choices=FEEDBACKS,
        default="none",
        help="none: open loop; lqr: TV-LQR; mpc: tracking NMPC",
    )
    g.add_argument(
        "--periods", type=_positive, default=None, help="periods to fly, > 0 (default 1; --end overrides)"
    )
    g.add_argument("--wind", choices=WIND_TYPES, help="plant wind model (default: the problem's)")
    g.add_argument(
        "--saturate",
        action="store_true",
        help="clip the applied decisions (feedback included) to the problem's declared bounds",
    )
    _add_weights(g)
    add_mpc_arguments(g)


def _positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        return checks.positive_number("value", float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got '{text}'") from None


def _tolerance(text: str) -> float:
    """argparse type: a number in (0, 1)."""
    try:
        v = checks.positive_number("value", float(text), high=1.0)
    except ValueError:
        v = 1.0
    if v >= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got '{text}'")
    return v


def _add_weights(g) -> None:
    g.add_argument(
        "--state-weight", type=_positive, default=None, help="TV-LQR state weight q > 0 (scaled states)"
    )
    g.add_argument("--input-weight", type=_positive, default=None, help="TV-LQR decision weight r > 0")


def add_floquet_parser(sub) -> None:
    """The ``floquet`` subcommand."""
    p = sub.add_parser("floquet", help="Floquet multipliers of a saved optimal orbit, open and closed loop")
    p.add_argument("folder", help="solution folder written by `laksa-ocp optimize`")
    p.add_argument("--problem", help="problem it solves (default: the one recorded in the folder)")
    p.add_argument("--feedback", choices=("none", "lqr"), default="lqr", help="closed loop law (none: skip)")
    p.add_argument(
        "--rtol", type=_tolerance, default=1e-8, help="CVODES relative tolerance of the monodromy, in (0, 1)"
    )
    p.add_argument("--json", help="also write the multipliers to this JSON file")
    _add_weights(p)
    p.set_defaults(func=cmd_floquet)


def _orbit(folder: str, problem_name: str | None):
    """The problem and the orbit saved in ``folder``, at the solution's parameters."""
    return saved_orbit(folder, problem_name)


def _gains(orbit, args, folder: str):
    """The TV-LQR gains of the saved law: its ``gains.npz`` when they match the orbit
    and the weights, else built now and saved there."""

    kw = {}
    if args.state_weight is not None:
        kw["state_weight"] = args.state_weight
    if args.input_weight is not None:
        kw["input_weight"] = args.input_weight
    try:
        opts = LqrOptions(**kw)
    except ValueError as exc:
        raise LaksaError(f"TV-LQR options: {exc}") from None
    t0 = time.perf_counter()
    g, loaded = gains_for_folder(folder, orbit, opts)
    state = "periodic" if g.converged else "NOT periodic"
    how = f"read from {Path(folder) / 'gains.npz'}" if loaded else "built"
    print(
        f"  TV-LQR: {g.periods} backward period(s), P(0) {state} to {g.periodicity:.1e}; "
        f"{how} in {time.perf_counter() - t0:.2f} s"
    )
    return g


def simulate_law(args: argparse.Namespace) -> int:
    """``simulate --law``: fly the saved law, write trajectory, summary and plots."""
    check_mpc_arguments(args)
    if args.out:
        check_output_folder(args.out)
    prob, orbit = _orbit(args.law, args.target)
    plant = apply_sets(prob, args.set) if args.set else None
    changes = {}
    if plant is not None:
        nominal = dict(zip(orbit.model.parameter_names, orbit.p.tolist(), strict=True))
        changes = {
            k: v
            for k, v in zip(orbit.model.parameter_names, plant.p.tolist(), strict=True)
            if v != nominal[k]
        }
    T = orbit.period
    end = args.end if args.end is not None else (args.periods or 1.0) * T
    periods = end / T
    out = check_output_folder(args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_law"))
    print(
        f"Flying the optimal law of {args.law} on {prob.name} for {periods:.3g} period(s) "
        f"({end * orbit.time_scale:.3g} s), feedback: {args.feedback}"
    )
    gains = _gains(orbit, args, args.law) if args.feedback == "lqr" else None
    limits = None
    if args.saturate:
        if prob.ocp is None:
            raise LaksaError(f"{prob.name}: --saturate needs the problem's [ocp] bounds")
        limits = decision_limits(orbit, prob.ocp.spec.bounds)
        named = [
            n
            for n, lo, hi in zip(orbit.chains.decision_names, *limits, strict=True)
            if np.isfinite([lo, hi]).any()
        ]
        print(f"  decisions clipped to their declared bounds: {', '.join(named) or 'none declared'}")
    limits = peak_limits(orbit, limits, args.peak_limit)
    if args.feedback == "mpc":
        from .cli_mpc import fly_mpc

        return fly_mpc(args, prob, orbit, limits, changes, end, out)
    law = OptimalControlLaw(orbit, gains, limits)
    opts = FlightOptions(rtol=prob.sim_options.rtol, atol=prob.sim_options.atol)
    t0 = time.perf_counter()
    rep = tracking_run(
        law, periods=math.ceil(periods), wind=args.wind, parameters=changes, options=opts, end=end
    )
    wall = time.perf_counter() - t0
    traj = rep.flight.trajectory
    summary = {
        "problem": prob.name,
        "law": str(Path(args.law).resolve()),
        "feedback": args.feedback,
        "saturated_decisions": bool(args.saturate),
        "plant": rep.perturbation,
        **trajectory_summary(traj, wall),
        "periods": rep.periods,
        "rms_tracking_error": rep.rms_error,
        "max_tracking_error": rep.max_error,
        "rms_by_state": rep.rms_by_state,
        "mean_objective": rep.mean_objective,
        "ocp_objective": rep.ocp_objective,
        "lqr_build_s": None if gains is None else gains.build_s,
    }
    print(rep.summary())
    print_warnings(traj.warnings)
    with StagedFolder(out) as staged:
        return write_trajectory_run(args, prob, traj, summary, staged)


def cmd_floquet(args: argparse.Namespace) -> int:
    """``floquet``: multipliers of the saved orbit, open loop and with the feedback law."""

    json_path = check_output_file(args.json) if args.json else None
    prob, orbit = _orbit(args.folder, args.problem)
    opts = FlightOptions(rtol=args.rtol, atol=args.rtol * 1e-2)
    print(f"Floquet multipliers of the optimal orbit {args.folder} ({prob.name}), T = {orbit.period:.6g} tau")
    result = {}
    t0 = time.perf_counter()
    fl = orbit_multipliers(OptimalControlLaw(orbit), options=opts)
    print(f"Open loop (optimal decisions replayed), {time.perf_counter() - t0:.1f} s:")
    print(fl.summary())
    result["open_loop"] = fl
    if args.feedback == "lqr":
        law = OptimalControlLaw(orbit, _gains(orbit, args, args.folder))
        t0 = time.perf_counter()
        fl = orbit_multipliers(law, options=opts)
        print(f"Closed loop (periodic TV-LQR), {time.perf_counter() - t0:.1f} s:")
        print(fl.summary())
        result["closed_loop"] = fl
    if json_path:
        data = {
            k: {
                "multipliers_re": np.real(v.multipliers).tolist(),
                "multipliers_im": np.imag(v.multipliers).tolist(),
                "spectral_radius": v.spectral_radius,
                "stable": v.stable,
            }
            for k, v in result.items()
        }
        write_json(json_path, {"problem": prob.name, **data})
        print(f"wrote {json_path}")
    return 0
