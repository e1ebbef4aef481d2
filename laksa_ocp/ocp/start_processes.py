"""The coarse homotopies of a multistart in parallel worker processes.

``[ocp.multistart] select_on_coarse`` solves every cold start on the coarse grid and
keeps the best; those solves are independent, and CasADi and IPOPT hold the interpreter,
so they run in separate processes: fresh interpreters of the same Python
(``subprocess``; as the ``spawn`` start method of ``multiprocessing``, but the caller's
main module is not imported again, so a script needs no ``__main__`` guard, and no fork
copies a process holding threads). Each worker rebuilds the problem from its picklable
parts (the model from its registered name and options, see :func:`problem_recipe`),
builds its start's NLP exactly as this process would, solves it and writes back the
coarse solution without its transcription (nodes, multipliers, status, objective,
statistics) and the CPU time it used. The parent keeps the best and continues it to the
declared grid on a transcription of its own, built as the worker's was: the numbers are
those of the serial path.

A worker that fails (an exception) or dies (killed, crashed) is reported as a lost start
with its status; the other starts' results are kept. Ctrl-C: the workers run in
sessions of their own (the terminal's interrupt reaches this process alone), and this
process terminates them before re-raising ``KeyboardInterrupt``; a worker whose parent
is gone ends itself. Compiled kernels (:mod:`laksa_ocp.native`) are shared through the
cache folder: a kernel compiled by two processes at once is written under a name of the
writing process and renamed into place atomically, so no process loads a half-written
object.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import pickle
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: seconds a terminated worker gets to end before it is killed
TERMINATE_GRACE_S = 5.0
#: seconds between two looks at the running workers
POLL_S = 0.1
#: what a worker's interpreter runs (the result file is its argument)
WORKER_COMMAND = "from laksa_ocp.ocp.start_processes import worker_main; worker_main()"


@dataclass(frozen=True)
class StartTask:
    """One start as sent to a worker: the arguments of the serial path's start
    (``problem_setup._start``) and the progress-line interval of the caller."""

    index: int
    recipe: dict[str, Any]
    setup: Any
    perturbation: float
    seed: int | None
    parametric: bool
    roundoff: tuple[float, Any] | None
    progress_every: float | None = None


@dataclass
class LostStart:
    """A start whose worker failed or died: no solution, its status says why."""

    status: str
    success: bool = False
    objective: float = math.nan
    cost: float = math.nan
    period: float = math.nan
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class StartOutcome:
    """What came back from one worker: its coarse solution (transcription ``None``) or a
    :class:`LostStart`, and the worker's CPU (user + system, its compiler runs
    included) and wall seconds."""

    solution: Any
    cpu_s: float
    wall_s: float


def problem_recipe(problem: Any) -> dict[str, Any] | None:
    """The picklable parts of a :class:`~laksa_ocp.problems.Problem`: every field but
    the model, and the model's registered name and build options (``None`` if the
    problem is of another kind or does not pickle: it is then solved in this process)."""
    from ..problems import Problem

    if not (is_dataclass(problem) and isinstance(problem, Problem)):
        return None
    model = problem.model
    options = getattr(model, "options", None)
    if options is None:
        return None
    recipe = {
        "model": (model.name, dict(options)),
        "fields": {f.name: getattr(problem, f.name) for f in fields(problem) if f.name != "model"},
    }
    try:
        pickle.dumps(recipe, protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # a user's law or setting that does not pickle
        log.info("multistart: the problem does not pickle (%s); its starts run in this process", exc)
        return None
    return recipe


def rebuild_problem(recipe: dict[str, Any]) -> Any:
    """The problem of :func:`problem_recipe` again (in a worker)."""
    from ..problems import Problem
    from ..registry import build_model

    name, options = recipe["model"]
    return Problem(model=build_model(name, **options), **recipe["fields"])


def can_start_processes() -> bool:
    """Whether this process may start worker processes (not inside a daemonic process,
    e.g. a Dask or multiprocessing pool worker)."""
    return not multiprocessing.current_process().daemon


def run_starts(tasks: Sequence[StartTask], processes: int) -> list[StartOutcome]:
    """Solve every task's coarse homotopy in at most ``processes`` workers at a time.

    Returns one outcome per task, in order. ``KeyboardInterrupt`` (or any other
    exception here) terminates every running worker and is re-raised.
    """
    outcomes: list[StartOutcome | None] = [None] * len(tasks)
    pending = list(range(len(tasks)))
    running: dict[int, tuple[subprocess.Popen, Path, float]] = {}
    sys.stdout.flush()
    sys.stderr.flush()
    with tempfile.TemporaryDirectory(prefix="laksa-ocp-starts-") as folder:
        try:
            while pending or running:
                while pending and len(running) < processes:
                    k = pending.pop(0)
                    result = Path(folder) / f"start_{k}.pickle"
                    running[k] = (_launch(tasks[k], result), result, time.perf_counter())
                time.sleep(POLL_S)
                for k in list(running):
                    proc, result, t0 = running[k]
                    if proc.poll() is None:
                        continue
                    del running[k]
                    outcomes[k] = _outcome(result, proc.returncode, time.perf_counter() - t0)
        except BaseException:
            _terminate([p for p, _, _ in running.values()])
            raise
    return [o for o in outcomes if o is not None]


def _launch(task: StartTask, result: Path) -> subprocess.Popen:
    """A worker: a fresh interpreter in a session of its own (a Ctrl-C at the terminal
    reaches this process alone), the task on its standard input, this package first on
    its path."""
    package_root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (package_root, env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [sys.executable, "-c", WORKER_COMMAND, str(result)],
        stdin=subprocess.PIPE,
        env=env,
        start_new_session=True,
    )
    assert proc.stdin is not None
    try:
        proc.stdin.write(pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL))
        proc.stdin.close()
    except OSError:  # the worker died at once: its exit code says so
        pass
    return proc


def _outcome(result: Path, exitcode: int, wall: float) -> StartOutcome:
    """A worker's result file as an outcome; none: the worker died."""
    try:
        kind, payload, cpu = pickle.loads(result.read_bytes())
    except (OSError, EOFError, pickle.UnpicklingError, ValueError):
        why = f"signal {-exitcode}" if exitcode < 0 else f"exit code {exitcode}"
        return StartOutcome(LostStart(f"worker process died ({why})"), math.nan, wall)
    if kind == "solved":
        return StartOutcome(payload, cpu, wall)
    return StartOutcome(LostStart(f"worker process failed: {payload}"), cpu, wall)


def _terminate(processes: list[subprocess.Popen]) -> None:
    for proc in processes:
        if proc.poll() is None:
            proc.terminate()
    deadline = time.monotonic() + TERMINATE_GRACE_S
    for proc in processes:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def worker_main() -> None:
    """A worker (``python -c WORKER_COMMAND result_file``): read a :class:`StartTask`
    from standard input, solve its coarse homotopy and write ``(kind, payload, cpu_s)``
    to the result file (``"solved"`` with the solution, or ``"failed"`` with the
    reason), renamed into place once complete."""
    result = Path(sys.argv[1])
    _end_with_parent()
    try:
        task: StartTask = pickle.loads(sys.stdin.buffer.read())
        message = ("solved", solve_task(task), own_cpu_s())
    except BaseException as exc:  # reported to the parent, never a traceback here
        text = str(exc).strip().splitlines()
        reason = f"{type(exc).__name__}: {text[-1]}" if text else type(exc).__name__
        message = ("failed", reason, own_cpu_s())
    partial = result.with_name(result.name + ".partial")
    partial.write_bytes(pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL))
    os.replace(partial, result)


def solve_task(task: StartTask) -> Any:
    """The coarse homotopy of one start, as the serial path solves it; the solution
    without its transcription (the parent builds its own)."""
    import contextlib

    from .monitor import progress_lines
    from .problem_setup import _start

    problem = rebuild_problem(task.recipe)
    start = _start(problem, task.setup, task.perturbation, task.seed, task.parametric, task.roundoff)
    label = f"start {task.index}: "
    lines = progress_lines(task.progress_every, label) if task.progress_every else contextlib.nullcontext()
    with lines:
        sol = start.solve_coarse()
    return replace(sol, transcription=None)


def own_cpu_s() -> float:
    """User + system CPU seconds of this process since it started, its finished child
    processes (a compiler's) included."""
    cpu = time.process_time()
    try:
        import resource
    except ImportError:  # no resource module (Windows): this process alone
        return cpu
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return cpu + children.ru_utime + children.ru_stime


def _end_with_parent() -> None:
    """End this process when its parent is gone (killed before it could end us)."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
