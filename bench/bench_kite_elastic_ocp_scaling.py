"""Cost of the KiteElastic OCP against the number of lumped masses per tether.

Builds ``kite_elastic/train_2_upper_manoeuvre`` with 2, 5 and 10 (or ``--masses ...``) lumped
masses on each of its four tethers (the train of ``models/kite_elastic/train_2.toml``
otherwise unchanged; the tension bounds on every segment and the altitude bound on every
mass follow the structure) and prints, for each, the number of states, the NLP size, the
CPU seconds to build the NLP with its derivatives, and the CPU seconds per IPOPT iteration
of the optimisation (``--iterations`` iterations from the cold start, no homotopy, MUMPS). The
exponents of a least-squares fit ``cost ~ states^k`` close the table (k = 1: linear).

The cold start is the problem's own (its reeling law flown from the equilibrium of each
structure). With ``--factor`` a second solve of one iteration at IPOPT print level 6 reads
the size of MUMPS' factor (``INFO(9)``: doubles held by the factorization, the fill-in)
from IPOPT's output and prints it per NLP variable; ``--orderings`` repeats the table
for each MUMPS fill-reducing ordering (``[ocp.solver] ordering``, IPOPT's
``mumps_pivot_order``). Run: ``python bench/bench_kite_elastic_ocp_scaling.py [--masses
2 5 10] [--intervals N] [--iterations N] [--factor] [--orderings metis amd ...]``
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import laksa_ocp as lk
from laksa_ocp.ocp.collocation import Transcription
from laksa_ocp.ocp.problem_setup import solve_problem
from laksa_ocp.resources import data_dir, model_file

PROBLEM = "kite_elastic/train_2_upper_manoeuvre"
SEGMENT_LIMITS = {1: 5000.0, 2: 5000.0, 3: 2300.0, 4: 2300.0}  # N, as in the problem file


def structure_bounds(masses: int) -> str:
    """Tension bounds on every segment and altitude bounds on every mass of the
    four tethers with ``masses`` lumped masses each."""
    out = []
    for j, limit in SEGMENT_LIMITS.items():
        for c in range(masses + 1):
            out.append(
                f'[[ocp.bounds]]\nname = "tether{j}_tensions"\ncomponent = {c}\n'
                f'lower = {{ value = 5.0, unit = "N" }}\nupper = {{ value = {limit}, unit = "N" }}\n'
            )
        for i in range(1, masses + 1):
            out.append(
                f'[[ocp.bounds]]\nname = "tether{j}_mass{i}_z"\nupper = {{ value = -10.0, unit = "m" }}'
            )
    return "\n".join(out)


def variant(masses: int, folder: Path) -> Path:
    """Problem file of the train with ``masses`` lumped masses on every tether."""
    model_text = model_file("kite_elastic", "train_2").read_text()
    model_text = re.sub(r"^masses = \d+", f"masses = {masses}", model_text, flags=re.M)
    model_path = folder / f"train_2_m{masses}.toml"
    model_path.write_text(model_text)
    text = (data_dir("problems") / f"{PROBLEM}.toml").read_text()
    head, *blocks = text.split("[[ocp.bounds]]")
    kept = [b for b in blocks if "_tensions" not in b and "_mass" not in b]
    tail = kept[-1]
    rest = tail[tail.index("[ocp.collocation]") :] if "[ocp.collocation]" in tail else ""
    kept[-1] = tail[: len(tail) - len(rest)] if rest else tail
    head = head.replace('parameters = "train_2"', f'parameters = "{model_path.as_posix()}"')
    body = head + "".join("[[ocp.bounds]]" + b for b in kept) + structure_bounds(masses) + "\n" + rest
    path = folder / f"train_2_upper_manoeuvre_m{masses}.toml"
    path.write_text(body)
    return path


def factor_doubles(prob, setup) -> int:
    """Largest MUMPS factor (``INFO(9)``, doubles) of one IPOPT iteration of ``setup``,
    read from IPOPT's output at print level 6 (written to the C-level stdout)."""
    spec = setup.spec
    one = replace(
        setup,
        spec=replace(
            spec,
            homotopy=replace(spec.homotopy, stages=(1.0,)),
            solver=replace(spec.solver, max_iter=1, print_level=6),
            refinement=replace(spec.refinement, passes=0),
        ),
    )
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+") as out:
        os.dup2(out.fileno(), 1)
        try:
            solve_problem(prob, one, refine=0)
        finally:
            sys.stdout.flush()
            os.dup2(saved, 1)
            os.close(saved)
        out.seek(0)
        sizes = [int(v) for v in re.findall(r"INFO\(9\)\) = (\d+)", out.read())]
    return max(sizes, default=-1)


def measure(masses: int, intervals: int, iterations: int, folder: Path, ordering: str, factor: bool) -> dict:
    prob = lk.load_problem(variant(masses, folder))
    setup = prob.ocp.with_grid(intervals, None)
    setup = replace(setup, spec=replace(setup.spec, solver=replace(setup.spec.solver, ordering=ordering)))
    spec = setup.spec
    c0 = time.process_time()
    tr = Transcription(prob.model, prob.p, spec)
    tr.structured_hessian(), tr.structured_jacobian()
    build = time.process_time() - c0
    one_stage = replace(
        setup,
        spec=replace(
            spec,
            homotopy=replace(spec.homotopy, stages=(1.0,)),
            solver=replace(spec.solver, max_iter=iterations),
            refinement=replace(spec.refinement, passes=0),
        ),
    )
    sol = solve_problem(prob, one_stage, refine=0)
    stage = sol.stats["stages"][0]
    return {
        "masses": masses,
        "states": prob.model.n_states,
        "variables": sol.stats["variables"],
        "constraints": sol.stats["constraints"],
        "build_cpu_s": build,
        "iterations": stage["iterations"],
        "cpu_per_iteration_s": stage["cpu_s"] / max(stage["iterations"], 1),
        "factor_doubles": factor_doubles(prob, setup) if factor else -1,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--masses", type=int, nargs="*", default=[2, 5, 10])
    ap.add_argument("--intervals", type=int, default=20)
    ap.add_argument("--iterations", type=int, default=10)
    ap.add_argument("--factor", action="store_true", help="also print the size of MUMPS' factor")
    ap.add_argument("--orderings", nargs="*", default=["metis"], help="MUMPS orderings to compare")
    args = ap.parse_args()
    for ordering in args.orderings:
        print(f"MUMPS ordering {ordering}")
        table(args, ordering)


def table(args: argparse.Namespace, ordering: str) -> None:
    head = ("masses", "states", "vars", "cons", "build cpu s", "iter", "cpu s/iter", "factor", "per var")
    widths = (6, 6, 7, 7, 11, 5, 10, 10, 7)
    print(" ".join(f"{h:>{w}s}" for h, w in zip(head, widths, strict=True)))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for m in args.masses:
            r = measure(m, args.intervals, args.iterations, Path(tmp), ordering, args.factor)
            rows.append(r)
            print(
                f"{r['masses']:6d} {r['states']:6d} {r['variables']:7d} {r['constraints']:7d} "
                f"{r['build_cpu_s']:11.2f} {r['iterations']:5d} {r['cpu_per_iteration_s']:10.3f} "
                f"{r['factor_doubles']:10d} {r['factor_doubles'] / r['variables']:7.1f}",
                flush=True,
            )
    if len(rows) >= 2:
        n = np.log([r["states"] for r in rows])
        keys = ["build_cpu_s", "cpu_per_iteration_s"] + (["factor_doubles"] if args.factor else [])
        for key in keys:
            k = np.polyfit(n, np.log([r[key] for r in rows]), 1)[0]
            print(f"fitted exponent of {key} in the number of states: {k:.2f}")


if __name__ == "__main__":
    from peak_memory import print_peak_memory

    main()
    print_peak_memory()
