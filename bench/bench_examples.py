"""The bundled LAKSA examples against LAKSA: CPU time of the integration on LAKSA's own
span and output grid and of the equilibrium with its eigenvalues, beside LAKSA's CPU
time, their ratio and the real-time factors.

Run:  python bench/bench_examples.py [--interpreted] [--repeat N] [problem ...]

* Figures are CPU seconds (user + sys of this process, ``time.process_time``), medians
  of ``--repeat`` warm runs (default 5): the model functions are built and compiled by
  a first run, whose time is printed as ``first s`` (it includes the compilation when
  the compile cache is empty; later processes load the compiled objects from the cache).
* The integration starts from the problem's initial state (its equilibrium) and runs
  over LAKSA's span with LAKSA's output step, with the problem's integrator tolerances
  (tighter than LAKSA's ``ode45``/``ode15s`` ones for most examples). Two figures:
  ``states s``, the integration alone (``laksa_ocp.simulate.integrate_states``: the
  states at every output point, with the checks between chunks, among them the ground
  contact from the ``altitude`` output), the work LAKSA's figure times (its integrator
  call: the post-processing of the 1501 pull-up rows LAKSA saved would alone cost more
  than its whole figure, at 4.4 ms of CPU per right-hand side); and ``with outputs s``,
  ``Problem.simulate``: the states and every control and output of the model at every
  output point (the trajectory LAKSA's post-processing gives). The ratio to LAKSA is
  printed for both; the real-time factors are simulated seconds per CPU second.
* LAKSA's CPU times are in ``bench/laksa_cpu_times.json`` (with their provenance): the
  reference data set's figures and, for the KiteSurf pull-up, a later side-by-side run.
  The ratio uses the smaller of the two LAKSA figures (the stricter comparison: the
  reference data were measured on a heavily loaded machine); both are printed.
* The first build's compile times are printed per problem (wall and compiler CPU
  seconds, and the largest group): run with an empty cache (``LAKSA_OCP_CACHE=$(mktemp
  -d)``) to see them.
* ``--interpreted`` runs everything in CasADi's interpreter (``LAKSA_OCP_COMPILE=0``).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import resource
import statistics
import sys
import time
from contextlib import redirect_stderr
from pathlib import Path

HERE = Path(__file__).parent


def cpu_median(f, repeat: int) -> float:
    """Median CPU seconds of ``f()`` over ``repeat`` runs."""
    times = []
    for _ in range(repeat):
        c0 = time.process_time()
        f()
        times.append(time.process_time() - c0)
    return statistics.median(times)


_COMPILED = re.compile(
    r"compiled (\S+) \((\d+) functions, (\d+) instructions\) in ([0-9.]+) s \(([0-9.]+) s CPU\)"
)


class _Tee(io.TextIOBase):
    """Standard error passed through and kept (to read the compile lines back)."""

    def __init__(self, through):
        self.through, self.text = through, []

    def write(self, s: str) -> int:
        self.through.write(s)
        self.text.append(s)
        return len(s)

    def flush(self) -> None:
        self.through.flush()


def compile_rows(text: str) -> list[tuple[str, int, float, float]]:
    """``(group, instructions, wall s, compiler CPU s)`` of every first build printed."""
    return [
        (m.group(1), int(m.group(3)), float(m.group(4)), float(m.group(5))) for m in _COMPILED.finditer(text)
    ]


def laksa_figure(entry: dict | None) -> tuple[float, str]:
    """The smaller LAKSA figure and which it is (``nan`` if none)."""
    if not entry:
        return float("nan"), "-"
    key = min(entry, key=entry.get)
    return float(entry[key]), key


def bench(name: str, case: dict, repeat: int) -> dict:
    import laksa_ocp as lk
    from laksa_ocp.simulate import integrate_states

    prob = lk.load_problem(name)
    out: dict = {"problem": name}
    if "equilibrium_eig_cpu_s" in case:
        c0 = time.process_time()
        prob.equilibrium()
        out["eq_first_s"] = time.process_time() - c0
        out["eq_s"] = cpu_median(prob.equilibrium, repeat)
        out["eq_laksa_s"], out["eq_laksa_which"] = laksa_figure(case["equilibrium_eig_cpu_s"])
        out["eq_laksa_all"] = case["equilibrium_eig_cpu_s"]
    if "integration_cpu_s" in case:
        x0 = prob.initial_state()
        end, step = case["span_tau"], case["step_tau"]
        c0 = time.process_time()
        traj = prob.simulate(end=end, step=step, x0=x0)
        out["sim_first_s"] = time.process_time() - c0
        out["status"] = traj.status
        out["points"] = len(traj)
        out["span_s"] = float(traj.t[-1] - traj.t[0])
        out["sim_s"] = cpu_median(lambda: prob.simulate(end=end, step=step, x0=x0), repeat)
        grid, opts = prob.tau_grid(end, step), prob.sim_options
        out["states_s"] = cpu_median(lambda: integrate_states(prob.system, prob.p, x0, grid, opts), repeat)
        out["sim_laksa_s"], out["sim_laksa_which"] = laksa_figure(case["integration_cpu_s"])
        out["sim_laksa_all"] = case["integration_cpu_s"]
        out["compiled"] = bool(traj.meta.get("compiled"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("problems", nargs="*", help="bundled problems (default: every LAKSA example)")
    ap.add_argument("--interpreted", action="store_true", help="CasADi's interpreter only")
    ap.add_argument("--repeat", type=int, default=5, help="warm runs per figure (median)")
    args = ap.parse_args()
    if args.interpreted:
        os.environ["LAKSA_OCP_COMPILE"] = "0"
    cases = json.loads((HERE / "laksa_cpu_times.json").read_text())["cases"]
    names = args.problems or list(cases)
    print("integration on LAKSA's span and output grid (CPU s; ratio = LAKSA / project, and real")
    print("time x, for the states alone / with every output at every point):")
    print(
        f"{'problem':<22} {'points':>6} {'first s':>8} {'states s':>9} {'with outputs s':>14} "
        f"{'LAKSA s':>18} {'ratio':>13} {'real time x':>13}  status"
    )
    rows = []
    for name in names:
        tee = _Tee(sys.stderr)
        with redirect_stderr(tee):
            r = bench(name, cases[name], args.repeat)
        r["compiles"] = compile_rows("".join(tee.text))
        rows.append(r)
        if "sim_s" in r:
            laksa = " / ".join(f"{v:g} ({k})" for k, v in r["sim_laksa_all"].items())
            ratios = f"{r['sim_laksa_s'] / r['states_s']:.0f}x / {r['sim_laksa_s'] / r['sim_s']:.0f}x"
            real = f"{r['span_s'] / r['states_s']:.0f} / {r['span_s'] / r['sim_s']:.0f}"
            print(
                f"{name:<22} {r['points']:>6} {r['sim_first_s']:>8.2f} {r['states_s']:>9.4f} "
                f"{r['sim_s']:>14.4f} {laksa:>18} {ratios:>13} {real:>13}  "
                f"{r['status']}{'' if r['compiled'] else ' (interpreted)'}",
                flush=True,
            )
    print("\nequilibrium + eigenvalues (CPU s; ratio = LAKSA / project):")
    print(f"{'problem':<22} {'first s':>8} {'project s':>10} {'LAKSA s':>26} {'ratio':>8}")
    for r in rows:
        if "eq_s" in r:
            laksa = " / ".join(f"{v:g} ({k})" for k, v in r["eq_laksa_all"].items())
            print(
                f"{r['problem']:<22} {r['eq_first_s']:>8.2f} {r['eq_s']:>10.5f} {laksa:>26} "
                f"{r['eq_laksa_s'] / r['eq_s']:>7.0f}x"
            )
    print("\nfirst build: compile times (0 groups when the cache already holds them; the wall")
    print("time of a loaded machine can be several times the compiler's CPU time):")
    print(f"{'problem':<22} {'groups':>6} {'wall s':>8} {'CPU s':>8}  largest group (instructions, CPU s)")
    for r in rows:
        c = r["compiles"]
        big = max(c, key=lambda row: row[3], default=None)
        largest = f"{big[0]} ({big[1]}, {big[3]:.1f})" if big else "-"
        wall, cpu = sum(x[2] for x in c), sum(x[3] for x in c)
        print(f"{r['problem']:<22} {len(c):>6} {wall:>8.1f} {cpu:>8.1f}  {largest}")

    def ratios(r: dict) -> list[float]:
        pairs = (("sim", "states"), ("eq", "eq"))
        return [r[f"{k}_laksa_s"] / r[f"{d}_s"] for k, d in pairs if f"{d}_s" in r]

    worst = min(x for r in rows for x in ratios(r))
    print(f"\nsmallest ratio (integration of the states, equilibrium + eigenvalues): {worst:.0f}x")
    outs = [r["sim_laksa_s"] / r["sim_s"] for r in rows if "sim_s" in r]
    print(f"smallest ratio of the integration with every output: {min(outs, default=float('nan')):.0f}x")
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
