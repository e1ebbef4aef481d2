"""Monte-Carlo flights of a saved optimal law (laksa_ocp.ocp.montecarlo, laksa-ocp
montecarlo): the flight kernel against the closed-loop flight of ``simulate --law``,
crashes counted, the serial and the Dask paths giving the same numbers.

One optimal law serves the module: the point-mass traction loop (6 states, 20
intervals, about 2 s to solve), saved as ``laksa-ocp optimize --out`` saves it and
flown with its TV-LQR feedback."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.ocp.flight import FlightOptions, tracking_run
from laksa_ocp.ocp.montecarlo import (
    FlightKernel,
    MonteCarloSpec,
    load_law,
    parse_distribution,
    run_montecarlo,
)
from laksa_ocp.parallel import dask_available
from tests.conftest import TRACTION_LOOP_ONE_START

#: looser than the problem's 1e-10: these tests compare paths, not accuracy
FLIGHT = FlightOptions(rtol=1e-8, atol=1e-10)


@pytest.fixture(scope="module")
def law_folder(tmp_path_factory):
    prob = lk.load_problem(TRACTION_LOOP_ONE_START)
    sol = prob.solve()
    assert sol.success, sol.status
    # recorded as the file it solves: a law folder names its problem, and a test file
    # resolves by its path (its stem is no bundled name)
    sol.problem = TRACTION_LOOP_ONE_START
    folder = tmp_path_factory.mktemp("mc") / "law"
    sol.save(folder)
    return folder


@pytest.fixture(scope="module")
def loaded(law_folder):
    return load_law(law_folder, "lqr")


@pytest.fixture(scope="module")
def specs(loaded):
    return {s.name: s for s in loaded[0].parameters.specs}


def test_kernel_flies_the_law_as_simulate_does(loaded):
    """On the nominal plant the kernel's mean output and worst tension are those of
    the closed-loop flight behind ``simulate --law --feedback lqr`` (tracking_run): the
    same ODE, law and output samples at the same tolerances, one interpreted and one
    possibly compiled (round-off and the integrator's error control differ: 1e-6)."""
    _, law = loaded
    kernel = FlightKernel.build(law, periods=2, options=FLIGHT)
    res = kernel.fly(kernel.p_nominal)
    rep = tracking_run(law, periods=2, options=FLIGHT)
    assert not res.crashed and rep.flight.trajectory.completed
    assert res.mean_output == pytest.approx(rep.mean_objective, rel=1e-6)
    worst = float(np.max(rep.flight.trajectory["tension_tether"]))
    assert res.worst_tension == pytest.approx(worst, rel=1e-6)
    assert res.t_end_s == pytest.approx(2 * law.orbit.period * law.orbit.time_scale, rel=1e-12)


def test_the_gust_phase_shifts_the_gust_not_the_law(loaded):
    """A gust phase is a shift of the plant's time with the law shifted alike: without
    gust (amplitude 0, no shear) any phase flies the same orbit (to the integrator's
    tolerance: 1e-6); with a 10 % gust, phase pi changes the run, a full gust period
    (2 pi) does not."""
    _, law = loaded
    kernel = FlightKernel.build(law, periods=1, wind="shear_gust", options=FLIGHT)
    assert kernel.gusty
    p = kernel.p_nominal.copy()
    names = kernel.parameter_names
    p[names.index("environment.shear_exponent")] = 0.0
    p[names.index("environment.gust_frequency")] = 0.5
    calm = [kernel.fly(p, phase) for phase in (0.0, 2.0)]
    assert not calm[0].crashed and not calm[1].crashed
    assert calm[1].mean_output == pytest.approx(calm[0].mean_output, rel=1e-6)
    assert calm[1].worst_tension == pytest.approx(calm[0].worst_tension, rel=1e-6)
    p[names.index("environment.gust_amplitude")] = 0.1
    gust = [kernel.fly(p, phase) for phase in (0.0, np.pi, 2 * np.pi)]
    assert abs(gust[1].mean_output / gust[0].mean_output - 1) > 1e-3
    assert gust[2].mean_output == pytest.approx(gust[0].mean_output, rel=1e-6)
    with pytest.raises(ValueError, match="shear_gust"):
        FlightKernel.build(law, periods=1, options=FLIGHT).fly(p, 1.0)


def test_crashed_runs_are_counted_with_their_reason(loaded, specs):
    """Winds from 2 to 12 m/s: below about 6 m/s the loop cannot be held and the kite
    falls. Crashed runs stay in the table with their reason; the crash rate counts them,
    the percentiles of the mean output are taken over the others."""
    _, law = loaded
    kernel = FlightKernel.build(law, periods=1, options=FLIGHT)
    spec = MonteCarloSpec((parse_distribution("environment.wind_speed=uniform:2,12", specs),), runs=8, seed=3)
    res = run_montecarlo(kernel, spec)
    assert [r.run for r in res.runs] == list(range(8))
    crashed = [r for r in res.runs if r.crashed]
    flown = [r for r in res.runs if not r.crashed]
    assert crashed and flown, [(r.parameters, r.crashed) for r in res.runs]
    for r in crashed:
        assert r.reason.startswith("altitude below zero at t =")
        assert r.t_end_s < law.orbit.period * law.orbit.time_scale
    s = res.summary()
    assert s["runs"] == 8 and s["crashes"] == len(crashed)
    assert s["crash_rate"] == pytest.approx(len(crashed) / 8)
    assert set(s["crash_reasons"]) == {r.run for r in crashed}
    means = [r.mean_output for r in flown]
    assert s["p50"] == pytest.approx(float(np.percentile(means, 50)), rel=1e-12)
    assert s["mean"] == pytest.approx(float(np.mean(means)), rel=1e-12)
    assert s["worst_tension_N"] == max(r.worst_tension for r in res.runs)


def test_an_integrator_failure_is_a_crash_with_cvodes_reason(loaded):
    """CVODES limited to 5 steps per segment fails on the first one: the run is a crash
    that says why, not an exception that loses the study."""
    _, law = loaded
    kernel = FlightKernel.build(law, periods=1, options=FlightOptions(rtol=1e-8, atol=1e-10, max_steps=5))
    res = run_montecarlo(kernel, MonteCarloSpec(runs=2))
    assert [r.crashed for r in res.runs] == [True, True]
    assert res.runs[0].reason.startswith("integrator failure after t = 0 s")
    assert res.summary()["crash_rate"] == 1.0 and math.isnan(res.summary()["mean"])


@pytest.mark.skipif(not dask_available(), reason='needs Dask: pip install -e ".[distributed]"')
def test_serial_and_two_worker_runs_give_the_same_numbers(law_folder, tmp_path, capsys):
    """``--workers 2`` (a LocalCluster) and the serial path fly each run from the
    same draws with the same (deserialised) functions: identical tables."""
    common = [
        "montecarlo", str(law_folder), "--runs", "4", "--periods", "1", "--seed", "7",
        "--set-dist", "environment.wind_speed=normal:10,1.5",
        "--set-dist", "aero.drag_coefficient=uniform:0.03,0.08:-",
    ]  # fmt: skip
    assert main([*common, "--out", str(tmp_path / "serial")]) == 0
    assert main([*common, "--workers", "2", "--out", str(tmp_path / "parallel.csv")]) == 0
    out = capsys.readouterr().out
    assert "4/4 runs flown" in out and "sent once per worker" in out
    serial = json.loads((tmp_path / "serial.json").read_text())
    parallel = json.loads((tmp_path / "parallel.json").read_text())
    assert serial["runs"] == parallel["runs"]
    assert (tmp_path / "serial.csv").read_text() == (tmp_path / "parallel.csv").read_text()
    assert parallel["summary"]["workers"] == 2 and serial["summary"]["workers"] == 0
    for k in ("mean", "p5", "p50", "p95", "crash_rate", "worst_tension_N"):
        assert serial["summary"][k] == parallel["summary"][k]
    assert math.isfinite(serial["summary"]["mean"])


def test_a_bad_distribution_is_an_input_error_naming_the_option(law_folder, capsys):
    code = main(
        ["montecarlo", str(law_folder), "--runs", "2", "--set-dist", "aero.drag_coefficient=normal:0.05"]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "--set-dist aero.drag_coefficient" in err and "two numbers" in err
