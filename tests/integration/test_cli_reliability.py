"""Data safety and exit codes of the command line: bad input is refused before any work,
physically impossible results are flagged, a failed or interrupted run never replaces a
good result, IPOPT is stopped by Ctrl-C and reports progress."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.cli import EPILOG, main
from laksa_ocp.ocp.monitor import IterationMonitor, progress_lines, watched


def _strict_json(path: Path):
    def refuse(token):
        raise ValueError(token)

    return json.loads(path.read_text(), parse_constant=refuse)


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["simulate", "kite_surf/pull_up", "--end", "-1"], "--end"),
        (["simulate", "kite_surf/pull_up", "--end", "nan"], "--end"),
        (["simulate", "kite_surf/pull_up", "--end", "inf"], "--end"),
        (["simulate", "kite_surf/pull_up", "--end", "0"], "--end"),
        (["optimize", "kite_surf/optimal_steering", "--intervals", "0"], "--intervals"),
        (["optimize", "kite_surf/optimal_steering", "--intervals", "100000000"], "--intervals"),
        (["optimize", "kite_surf/optimal_steering", "--degree", "0"], "--degree"),
        (["optimize", "kite_surf/optimal_steering", "--degree", "99"], "--degree"),
        (["optimize", "kite_surf/optimal_steering", "--refine", "-1"], "--refine"),
        (["simulate", "kite_surf/optimal_steering", "--law", "x", "--periods", "0"], "--periods"),
        (["simulate", "kite_surf/optimal_steering", "--law", "x", "--periods", "nan"], "--periods"),
        (["simulate", "kite_surf/optimal_steering", "--law", "x", "--state-weight", "-1"], "--state-weight"),
        (["floquet", "x", "--rtol", "-1"], "--rtol"),
    ],
)
def test_bad_flags_are_one_line_naming_the_flag(capsys, argv, flag):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err


def test_help_documents_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "-h"])
    out = capsys.readouterr().out
    for code in ("0 ", "2 ", "3 ", "130"):
        assert f"  {code}" in out
    assert "130  interrupted" in EPILOG


def test_bad_set_values_and_outputs_are_refused_before_any_work(capsys, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("precious")
    cases = [
        (["trim", "kite_surf", "--set", "environment.wind_speed=nan"], "environment.wind_speed"),
        (["trim", "kite_surf", "--set", "environment.wind_speed"], "--set"),
        (["trim", "kite_surf", "--set", "environment.nope=3"], "environment.nope"),
        (["trim", "kite_surf", "--json", "/proc/x.json"], "/proc"),
        (["trim", "kite_surf", "--json", str(tmp_path)], "is a folder"),
        (["simulate", "kite_surf/pull_up", "--out", "/proc/x"], "/proc"),
        (["simulate", "kite_surf/pull_up", "--out", str(afile)], "existing file"),
        (["optimize", "kite_surf/optimal_steering", "--out", str(afile / "x")], "is not a folder"),
        (["simulate", "kite_surf/optimal_steering", "--law", str(tmp_path / "none")], "no such folder"),
    ]
    for argv, what in cases:
        t0 = time.perf_counter()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and what in err[0], (argv, err)
        # refused before the solve/integration (loading a problem takes well under 5 s)
        assert time.perf_counter() - t0 < 5.0, argv
    assert afile.read_text() == "precious"


def test_problem_file_errors_come_before_any_result(capsys, tmp_path):
    bad = tmp_path / "bad_plot.toml"
    bad.write_text('extends = "kite_surf/pull_up"\n[[plots]]\nname = "x"\nsignals = ["no_such"]\n')
    out = tmp_path / "o"
    assert main(["simulate", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "plots[0].signals" in err and "no_such" in err
    assert not out.exists()


def test_unphysical_equilibrium_is_flagged(capsys, tmp_path):
    """No wind: the root of the KiteSurf equations has lines in compression."""
    js = tmp_path / "eq.json"
    assert main(["trim", "kite_surf", "--set", "environment.wind_speed=0", "--json", str(js)]) == 3
    out = capsys.readouterr().out
    assert "WARNING: not a physical equilibrium" in out and "compressive" in out
    assert not js.exists()  # an unphysical result never takes the place of a good one
    data = _strict_json(tmp_path / "eq.failed.json")
    assert data["status"] == "unphysical" and any("compressive" in w for w in data["warnings"])
    eq = lk.load_problem("kite_surf").equilibrium()
    assert eq.status == "ok" and eq.warnings == []


def test_vertical_rod_tether_in_compression_is_flagged():
    """KiteFlex at 0.1 m/s: the trim finds the kite balanced on top of its rods (their
    tension outputs are magnitudes; the signed axial forces are negative)."""
    prob = lk.load_problem("kite_flex/ground_gen")
    prob.parameters = prob.parameters.replace({"environment.wind_speed": 0.1})
    eq = prob.equilibrium()
    assert eq.status == "unphysical"
    assert any("axial tether force at node 0 is compressive" in w for w in eq.warnings)


def test_collapsing_step_ends_quickly_and_keeps_the_good_result(capsys, tmp_path):
    """KiteSurf steering without wind: the kite falls onto its lines and the step of the
    integrator collapses; the run stops in bounded time, exit 3, the partial trajectory
    beside the previous good result."""
    out = tmp_path / "steer"
    assert main(["simulate", "kite_surf/pull_up", "--end", "0.2", "--no-plots", "--out", str(out)]) == 0
    capsys.readouterr()
    t0 = time.process_time()
    argv = ["simulate", "kite_surf/steering", "--set", "environment.wind_speed=0", "--end", "5"]
    assert main([*argv, "--no-plots", "--out", str(out)]) == 3
    # bounded work: the chunk runs into max_steps, its redo into the collapse guard
    # (about 12 s of CPU; the run without them crawled on at steps of 1e-17). CPU time,
    # not wall time, so that a busy machine does not decide
    assert time.process_time() - t0 < 60.0
    text = capsys.readouterr().out
    assert "step_collapse" in text and "WARNING" in text
    assert _strict_json(out / "summary.json")["status"] == "completed"  # the good one
    failed = _strict_json(tmp_path / "steer.failed" / "summary.json")
    assert failed["status"] == "step_collapse" and failed["warnings"]
    partial = lk.Trajectory.load(tmp_path / "steer.failed" / "trajectory.npz")
    assert 0 < partial.tau[-1] < 5.0 and not partial.plausible


def test_failed_solve_never_replaces_a_good_result(capsys, tmp_path):
    good = tmp_path / "sol"
    good.mkdir()
    (good / "summary.json").write_text('{"success": true}')
    capped = tmp_path / "capped.toml"
    capped.write_text('extends = "kite_surf/optimal_steering"\n[ocp.solver]\nmax_iter = 3\n')
    assert main(["optimize", str(capped), "--intervals", "6", "--no-plots", "--out", str(good)]) == 3
    assert "not a good result" in capsys.readouterr().out
    assert (good / "summary.json").read_text() == '{"success": true}'
    failed = _strict_json(tmp_path / "sol.failed" / "summary.json")
    assert failed["success"] is False and (tmp_path / "sol.failed" / "nodes.npz").exists()


class _SigintObjective(ca.Callback):
    """f(x) = |x - 1|^2 that sends this process a SIGINT at its ``at``-th evaluation, as
    a user's Ctrl-C in the middle of a solve."""

    def __init__(self, n: int, at: int):
        ca.Callback.__init__(self)
        self.n, self.at, self.calls = n, at, 0
        self.construct("sigint_objective", {"enable_fd": True})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def eval(self, arg):
        self.calls += 1
        if self.calls == self.at:
            os.kill(os.getpid(), signal.SIGINT)
        x = np.asarray(arg[0]).ravel()
        return [float(np.sum((x - 1.0) ** 2) + np.sum((x[1:] - x[:-1] ** 2) ** 2))]


def test_ctrl_c_stops_ipopt_and_raises_keyboard_interrupt():
    n = 4
    x = ca.MX.sym("x", n)
    f = _SigintObjective(n, at=6)
    monitor = IterationMonitor(n, 0, 0, np.zeros(0), np.zeros(0))
    opts = {
        "iteration_callback": monitor,
        "ipopt.print_level": 0,
        "print_time": False,
        "error_on_fail": False,
    }
    opts["ipopt.hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": f(x)}, opts)
    before = signal.getsignal(signal.SIGINT)  # Python's default, or SIG_IGN when started in the background
    with pytest.raises(KeyboardInterrupt), watched(monitor):
        solver(x0=np.full(n, -1.0))
    assert solver.stats()["return_status"] == "User_Requested_Stop"
    assert signal.getsignal(signal.SIGINT) is before  # handler restored


def test_progress_lines_without_verbose(capsys):
    x = ca.SX.sym("x", 2)
    monitor = IterationMonitor(2, 1, 0, np.array([1.0]), np.array([1.0]))
    opts = {"iteration_callback": monitor, "ipopt.print_level": 0, "print_time": False}
    solver = ca.nlpsol("s", "ipopt", {"x": x, "f": ca.sumsqr(x), "g": x[0] + x[1]}, opts)
    with progress_lines(every=0.0), watched(monitor, "[toy] "):
        solver(x0=[3.0, -1.0], lbg=1.0, ubg=1.0)
    lines = [ln for ln in capsys.readouterr().out.splitlines() if "IPOPT iteration" in ln]
    assert lines and "objective" in lines[0] and "max constraint violation" in lines[0]
    with watched(monitor):  # outside progress_lines: silent
        solver(x0=[3.0, -1.0], lbg=1.0, ubg=1.0)
    assert "IPOPT iteration" not in capsys.readouterr().out


def test_ctrl_c_on_the_command_line(tmp_path):
    """A SIGINT while `optimize` runs (building, simulating the guess or in IPOPT): one
    line, exit 130, nothing written, the previous result untouched."""
    good = tmp_path / "sol"
    good.mkdir()
    (good / "summary.json").write_text("good")
    cmd = [sys.executable, "-m", "laksa_ocp.cli", "optimize", "kite_surf/optimal_steering", "--no-plots"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [*cmd, "--out", str(good)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    # once the command has started its work (its first line is printed after the
    # imports and the problem check), interrupt it a little later
    first = proc.stdout.readline()
    assert first.startswith("Optimal control of"), first
    time.sleep(3.0)
    proc.send_signal(signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        proc.kill()  # never leave the child running into the next tests
        out, err = proc.communicate()
        pytest.fail(f"optimize did not stop within 120 s of SIGINT: {err[-2000:]}")
    assert proc.returncode == 130, (out, err)
    assert err.strip().splitlines() == ["interrupted: nothing was written"], err
    assert (good / "summary.json").read_text() == "good"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sol"]


def test_wall_clock_budget_stops_an_integration_with_what_it_computed():
    from dataclasses import replace

    prob = lk.load_problem("kite_acrobat/example")
    options = replace(prob.sim_options, max_wall_time=0.2, chunk=10)
    traj = prob.simulate(end=500.0, options=options)
    assert traj.status == "time_limit" and "wall-clock budget" in traj.message
    assert 0 < traj.tau[-1] < 500.0 and np.all(np.isfinite(traj.y))
