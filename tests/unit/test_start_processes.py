"""The coarse starts of ``[ocp.multistart]`` in worker processes
(``laksa_ocp.ocp.start_processes``): the same numbers as the serial path, a lost worker
reported with the other starts kept, Ctrl-C ending every worker, the process count
option, and the compiled-kernel cache shared by concurrent processes. The solves are
the small point-mass loop on 5/10 intervals (a few seconds each)."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import pytest

import laksa_ocp as lk
from laksa_ocp import native
from laksa_ocp.checks import ArgumentError
from laksa_ocp.cli import main
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp import start_processes
from laksa_ocp.ocp.multistart import MAX_STARTS, Multistart, usable_cores
from laksa_ocp.ocp.problem_setup import solve_problem
from laksa_ocp.ocp.start_processes import LostStart, StartTask, problem_recipe, rebuild_problem, run_starts

ROOT = Path(__file__).resolve().parents[2]

LOOP = (
    'extends = "point_mass/traction_loop"\n'
    "[ocp.collocation]\nintervals = 10\ndegree = 3\n"
    "[ocp.homotopy]\nstages = [0.0, 1.0]\ntracking_weight = 1.0\ncoarse_intervals = 5\n"
    "[ocp.multistart]\nstarts = 2\nperturbation = 1e-4\nseed = 1\nselect_on_coarse = true\n"
)


def _loop(tmp_path, extra: str = ""):
    f = tmp_path / "loop.toml"
    f.write_text(LOOP + extra)
    return lk.load_problem(f)


class _Abort:
    """Unpickled in a worker, ends it at once by SIGABRT (a crashed worker)."""

    def __reduce__(self):
        return (os.abort, ())


class _Exit:
    """Unpickled in a worker, ends it with exit code 7 (a worker that dies)."""

    def __reduce__(self):
        return (os._exit, (7,))


def test_processes_option_reads_checks_and_counts_workers(tmp_path):
    prob = _loop(tmp_path, "processes = 1\n")
    assert prob.ocp.multistart.processes == 1
    assert Multistart().processes == 0  # default: one per start up to the cores
    for bad in ("-1", str(MAX_STARTS + 1), '"two"'):
        with pytest.raises(ProblemError, match=r"loop\.toml.*ocp\.multistart\.processes"):
            _loop(tmp_path, f"processes = {bad}\n")
    ms = Multistart(starts=3, perturbation=1e-6)
    assert ms.worker_count() == min(3, usable_cores())
    assert ms.worker_count(jobs=2) == 2 and ms.worker_count(jobs=8) == 3  # never more than the starts
    assert replace(ms, processes=1).worker_count() == 1
    assert replace(ms, processes=1).worker_count(jobs=2) == 2  # --jobs overrides the file
    with pytest.raises(ArgumentError, match="jobs"):
        prob.solve(jobs=0)


def test_jobs_flag_is_range_checked(capsys):
    for bad in ("0", "-2", str(MAX_STARTS + 1), "two"):
        with pytest.raises(SystemExit) as stop:
            main(["optimize", "point_mass/traction_loop", "--jobs", bad])
        assert stop.value.code == 2
        err = capsys.readouterr().err
        assert "--jobs" in err and "Traceback" not in err


def test_a_problem_rebuilds_from_its_recipe():
    prob = lk.load_problem("point_mass/traction_loop")
    recipe = problem_recipe(prob)
    again = rebuild_problem(pickle.loads(pickle.dumps(recipe)))
    assert again.model.name == prob.model.name and again.model.options == prob.model.options
    assert dict(again.parameters) == dict(prob.parameters) and again.ocp == prob.ocp
    assert problem_recipe(object()) is None  # not a Problem: solved in this process


def test_parallel_starts_give_the_serial_numbers_bit_for_bit(tmp_path):
    """Each start's arithmetic is that of the serial path: every start's coarse
    objective and the continued optimum are equal to the last bit, and the CPU is the
    sum over the processes."""
    prob = _loop(tmp_path)
    serial = solve_problem(prob, refine=0, jobs=1)
    parallel = solve_problem(prob, refine=0, jobs=2)
    ms_s, ms_p = serial.stats["multistart"], parallel.stats["multistart"]
    assert ms_s["processes"] == 1 and ms_p["processes"] == 2
    assert [r["objective"] for r in ms_p["starts"]] == [r["objective"] for r in ms_s["starts"]]
    assert [r["iterations"] for r in ms_p["starts"]] == [r["iterations"] for r in ms_s["starts"]]
    assert ms_p["kept"] == ms_s["kept"] == 1  # the perturbed start is the better one here
    assert all(r["success"] for r in ms_p["starts"])
    assert parallel.objective == serial.objective and parallel.period == serial.period
    assert parallel.success and parallel.transcription.N == 10
    # every worker's CPU (its interpreter start, build and solve) is counted
    assert ms_p["cpu_s"] >= sum(r["cpu_s"] for r in ms_p["starts"]) > 0
    assert ms_p["wall_s"] > 0


def test_a_lost_worker_is_reported_and_the_other_start_kept(tmp_path, monkeypatch):
    prob = _loop(tmp_path)
    launch = start_processes._launch

    def crash_first(task, result):
        return launch(replace(task, recipe=_Abort()) if task.index == 0 else task, result)

    monkeypatch.setattr(start_processes, "_launch", crash_first)
    sol = solve_problem(prob, refine=0, jobs=2)
    starts = sol.stats["multistart"]["starts"]
    assert starts[0]["status"] == f"worker process died (signal {int(signal.SIGABRT)})"
    assert not starts[0]["success"] and starts[1]["success"]
    assert sol.stats["multistart"]["kept"] == 1 and sol.success
    # the start continued is the one that came back
    assert sol.stats["coarse_start"]["objective"] == starts[1]["objective"]


def test_failed_and_dead_workers_have_their_status():
    recipe = problem_recipe(lk.load_problem("point_mass/traction_loop"))
    bad_model = {**recipe, "model": ("no_such_model", {})}
    tasks = [
        StartTask(0, bad_model, None, 0.0, None, False, None),
        StartTask(1, _Exit(), None, 0.0, None, False, None),
    ]
    out = run_starts(tasks, 2)
    assert isinstance(out[0].solution, LostStart) and isinstance(out[1].solution, LostStart)
    assert out[0].solution.status.startswith("worker process failed: KeyError")
    assert "no_such_model" in out[0].solution.status
    assert out[1].solution.status == "worker process died (exit code 7)"


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table in /proc")
def test_ctrl_c_ends_every_worker_with_one_line_and_exit_130(tmp_path):
    """SIGINT to the command's process group (what a terminal's Ctrl-C does) while the
    workers solve: one line, exit code 130, nothing written, no worker left."""
    problem = tmp_path / "loop.toml"
    problem.write_text(LOOP.replace("intervals = 10", "intervals = 40").replace("= 5\n", "= 20\n"))
    out = tmp_path / "out"
    cli = subprocess.Popen(
        [sys.executable, "-m", "laksa_ocp.cli", "optimize", str(problem), "--refine", "0", "--jobs", "2"]
        + ["--out", str(out), "--no-plots"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,
    )
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while len(workers) < 2 and time.monotonic() < deadline and cli.poll() is None:
        time.sleep(0.2)
        workers = _children(cli.pid)
    assert len(workers) == 2, "the two workers did not start"
    time.sleep(2.0)  # inside their solves
    os.killpg(cli.pid, signal.SIGINT)
    stdout, stderr = cli.communicate(timeout=60)
    assert cli.returncode == 130, stderr
    assert stderr.strip().splitlines()[-1] == "interrupted: nothing was written"
    assert "Traceback" not in stderr and "Traceback" not in stdout
    assert not out.exists()
    time.sleep(0.5)
    assert not any(_alive(w) for w in workers)


KERNEL_SCRIPT = textwrap.dedent(
    """
    import sys, casadi as ca, numpy as np
    from laksa_ocp import native
    x = ca.SX.sym("x", 3)
    fn = ca.Function("shared_kernel", [x], [ca.hessian(ca.sin(x[0] * x[1]) * ca.exp(x[2]), x)[0]])
    compiled = native.compile_function(fn)
    assert compiled is not fn, "not compiled"
    v = np.array([0.3, -1.2, 0.5])
    assert np.allclose(np.asarray(compiled(v)), np.asarray(fn(v)), rtol=1e-13, atol=1e-13)
    """
)


@pytest.mark.skipif(native.c_compiler() is None, reason="no C compiler on this machine")
def test_two_processes_compiling_one_kernel_at_once_share_the_cache(tmp_path):
    """Two workers that compile the same kernel into an empty cache at the same time:
    both load a whole object (written under a name of its own, renamed into place), one
    object is left and no partial file."""
    env = {**os.environ, "LAKSA_OCP_CACHE": str(tmp_path), "LAKSA_OCP_COMPILE": "1"}
    runs = [
        subprocess.Popen(
            [sys.executable, "-c", KERNEL_SCRIPT], env=env, cwd=ROOT, stderr=subprocess.PIPE, text=True
        )
        for _ in range(2)
    ]
    for run in runs:
        _, err = run.communicate(timeout=300)
        assert run.returncode == 0, err
    assert len(list(tmp_path.glob("shared_kernel_*.so"))) == 1
    assert [p.name for p in tmp_path.iterdir() if not p.name.endswith(".so")] == []


def test_the_multistart_line_gives_processes_cpu_and_wall():
    from laksa_ocp.cli import multistart_line

    record = {
        "starts": [{"success": True, "objective": 4947.97, "status": "Solve_Succeeded"}] * 2,
        "compared_on_intervals": 15,
        "kept": 1,
        "processes": 2,
        "cpu_s": 117.58,
        "wall_s": 61.04,
    }
    line = multistart_line(record)
    assert "start 1 kept; 2 processes, 117.6 s CPU in all, 61.0 s wall" in line
    assert "one process" in multistart_line({**record, "processes": 1})


def test_progress_lines_of_a_worker_name_its_start(capsys):
    import casadi as ca
    import numpy as np

    from laksa_ocp.ocp.monitor import IterationMonitor, progress_interval, progress_lines, watched

    x = ca.SX.sym("x", 2)
    monitor = IterationMonitor(2, 1, 0, np.array([1.0]), np.array([1.0]))
    opts = {"iteration_callback": monitor, "ipopt.print_level": 0, "print_time": False}
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]}, opts)
    assert progress_interval() is None
    with progress_lines(every=0.0, prefix="start 1: "), watched(monitor, "[5 intervals] "):
        assert progress_interval() == 0.0
        solver(x0=[3.0, -1.0], lbg=1.0, ubg=1.0)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "IPOPT iteration" in ln]
    assert lines and all(ln.lstrip().startswith("start 1: [5 intervals] IPOPT iteration") for ln in lines)
