"""Command-line pieces of flight data and identification.

``laksa-ocp simulate PROBLEM --csv FLIGHT.csv [--csv-signals a,b]`` also writes the
simulated signals as flight data; ``laksa-ocp identify PROBLEM --data FLIGHT.csv --free
aero.Clbeta,aero.Cnr --signals euler_angles[0],tension_B+ [--noise NAME=SPEC]
[--json FILE] [--out DIR]`` fits the free parameters to the measured signals.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from .cli_common import add_shared_options
from .exceptions import LaksaError


def _names(text: str | None, option: str) -> list[str]:
    names = [n.strip() for n in (text or "").split(",") if n.strip()]
    if text is not None and not names:
        raise LaksaError(f"{option}: expected a comma-separated list of names")
    return names


def add_csv_arguments(p: argparse.ArgumentParser) -> None:
    """``--csv`` and ``--csv-signals`` of ``simulate``."""
    p.add_argument(
        "--csv", metavar="FILE", help="also write the signals as a flight-data CSV (SI, 'name [unit]')"
    )
    p.add_argument(
        "--csv-signals",
        metavar="NAMES",
        help="comma-separated signals for --csv (default: every state, control and output)",
    )


def check_csv_path(args: argparse.Namespace) -> None:
    """Check the ``--csv`` path before any work (an unwritable place is bad input)."""
    if getattr(args, "csv", None):
        from .output import check_output_file

        args.csv = check_output_file(args.csv)


def write_csv_if_asked(args: argparse.Namespace, traj) -> None:
    """Write the trajectory as flight data when ``--csv`` was given."""
    if not getattr(args, "csv", None):
        return
    from .flight_data import FlightData

    names = _names(args.csv_signals, "--csv-signals") if args.csv_signals else None
    try:
        data = FlightData.from_trajectory(traj, names)
    except KeyError as exc:
        raise LaksaError(f"--csv-signals: {str(exc).strip(chr(34) + chr(39))}") from None
    path = data.to_csv(args.csv)
    print(f"Flight data written to {Path(path).resolve()} ({len(data)} samples, {len(data.names)} signals)")


def _noise(items: list[str]) -> dict[str, float | str]:
    out: dict[str, float | str] = {}
    for item in items:
        if "=" not in item:
            raise LaksaError(
                f"--noise expects NAME=SPEC (e.g. euler_angles=0.5deg, tension_B+=2%), got '{item}'"
            )
        k, v = (s.strip() for s in item.split("=", 1))
        v = v.replace("deg", " deg").replace("  ", " ").strip()
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v
    return out


def _values(items: list[str], option: str) -> dict[str, float]:
    out = {}
    for item in items:
        if "=" not in item:
            raise LaksaError(f"{option} expects NAME=VALUE, got '{item}'")
        k, v = (s.strip() for s in item.split("=", 1))
        try:
            out[k] = float(v)
        except ValueError:
            raise LaksaError(f"{option} {k}: '{v}' is not a number") from None
    return out


def _bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for item in items:
        k, _, rng = item.partition("=")
        lo, sep, hi = rng.partition(":")
        try:
            if not sep:
                raise ValueError
            out[k.strip()] = (float(lo) if lo.strip() else -math.inf, float(hi) if hi.strip() else math.inf)
        except ValueError:
            raise LaksaError(f"--bounds expects NAME=LOWER:UPPER (SI), got '{item}'") from None
    return out


def add_identify_parser(sub) -> None:
    """The ``identify`` subcommand."""
    from .identification.options import HESSIANS, IdentificationOptions

    p = sub.add_parser(
        "identify", help="fit free parameters to measured flight data (output-error least squares)"
    )
    p.add_argument("target", help="model name, bundled problem or TOML path (its parameters are the start)")
    p.add_argument("--data", required=True, metavar="FLIGHT.csv", help="flight data (see `simulate --csv`)")
    p.add_argument("--free", required=True, metavar="NAMES", help="comma-separated free parameters")
    p.add_argument(
        "--signals",
        metavar="NAMES",
        help="comma-separated measured signals (states, outputs, components name[i]); default: the Euler "
        "angles and every line tension the model outputs",
    )
    p.add_argument(
        "--noise",
        action="append",
        default=[],
        metavar="NAME=SPEC",
        help="noise standard deviation of a signal (or vector signal): SI number, 2%%, 0.5deg",
    )
    p.add_argument("--start", action="append", default=[], metavar="NAME=VALUE", help="start value (SI)")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI", help="bounds (SI)")
    add_shared_options(p, "--set")
    p.add_argument("--interval", type=float, default=0.1, help="collocation interval [s] (default 0.1)")
    p.add_argument(
        "--samples-per-interval", type=int, help="samples per collocation interval (overrides --interval)"
    )
    p.add_argument("--hessian", choices=HESSIANS, default=IdentificationOptions().hessian)
    p.add_argument("--compile", action="store_true", help="compile the derivative kernels to C (cached)")
    p.add_argument("--json", metavar="FILE", help="write the estimates, std, correlations and report as JSON")
    p.add_argument(
        "--out", metavar="DIR", help="folder for identified.toml, residuals.png, identification.json"
    )
    p.add_argument("--verbose", action="store_true", help="print IPOPT's iterations")
    p.set_defaults(func=cmd_identify)


def default_signals(model) -> list[str]:
    """Euler angles and the scalar line tensions of ``model``."""
    out = []
    if "euler_angles" in model.output_names:
        out += [f"euler_angles[{i}]" for i in range(3)]
    out += [v.name for v in model.outputs if v.name.startswith("tension_") and v.size == 1]
    return out


def cmd_identify(args: argparse.Namespace) -> int:
    from .cli_common import apply_sets, finish, write_json_result
    from .identification import IdentificationOptions
    from .output import StagedFolder, check_output_file, check_output_folder
    from .problems import load_problem

    prob = load_problem(args.target)
    out = check_output_folder(
        args.out or Path("laksa_output") / (prob.name.replace("/", "_") + "_identification")
    )
    json_path = check_output_file(args.json) if args.json else None
    prob = apply_sets(prob, args.set)
    free = _names(args.free, "--free")
    signals = _names(args.signals, "--signals") if args.signals else default_signals(prob.model)
    try:
        options = IdentificationOptions(
            interval=args.interval,
            samples_per_interval=args.samples_per_interval,
            hessian=args.hessian,
            compile=args.compile,
            print_level=5 if args.verbose else 0,
        )
    except ValueError as exc:
        raise LaksaError(str(exc)) from None
    print(f"Identifying {', '.join(free)} of {prob.name} (model {prob.model.name}) from {args.data}")
    print(f"  measured: {', '.join(signals)}")
    res = prob.identify(
        args.data,
        free=free,
        signals=signals,
        noise=_noise(args.noise),
        start=_values(args.start, "--start"),
        bounds=_bounds(args.bounds),
        options=options,
    )
    print(res.summary())
    if json_path is not None:
        write_json_result(json_path, res.to_dict(), res.success)
    with StagedFolder(out) as staged:
        res.save(staged.path)
        return finish(staged, res.success, "Results (identification.json, identified.toml, residuals.png)")
