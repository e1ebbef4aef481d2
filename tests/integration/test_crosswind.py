"""Crosswind pieces that need no OCP solve: the figure-eight cold start, Loyd's limit
from the model's own aerodynamics, the wind-window and phase plots, and the bundled
crosswind pumping problems' declarations. The solves themselves are in
``test_ocp_crosswind.py`` (``-m slow``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp.crosswind import loyd_limit, mean_elevation, path_crossings
from laksa_ocp.ocp.orbit_guess import FigureEightOrbit, orbit_states
from laksa_ocp.plotting import Panel, reel_out_mask, save_panels, wind_window_angles
from laksa_ocp.resources import data_dir
from laksa_ocp.results import Trajectory

LOOPS = "kite_flex/crosswind_pumping"
EIGHTS = "kite_flex/crosswind_pumping_eight"


def _parameter(prob, name: str) -> float:
    return float(prob.p[prob.model.parameter_names.index(name)])


def _eight() -> FigureEightOrbit:
    return FigureEightOrbit(
        axis_elevation=math.radians(30.0),
        half_width=math.radians(25.0),
        half_height=math.radians(8.0),
        ground_speed=40.0,
        radius=300.0,
    )


def test_figure_eight_path_lies_in_the_window_and_crosses_its_centre():
    """The Lissajous path stays on the 300 m sphere, spans the declared azimuth and
    elevation amplitudes, crosses the centre twice per period, climbing both times
    (towards +y first), and its mean ground speed is the declared one (the period is
    length / speed)."""
    orbit = _eight()
    t = np.linspace(0.0, orbit.period, 4001)
    r = orbit.positions(t)
    assert np.allclose(np.linalg.norm(r, axis=1), 300.0, rtol=1e-12)
    az, el = wind_window_angles(r)
    assert az.max() == pytest.approx(25.0, abs=1e-3) and az.min() == pytest.approx(-25.0, abs=1e-3)
    assert el.max() == pytest.approx(38.0, abs=1e-3) and el.min() == pytest.approx(22.0, abs=1e-3)
    assert (az[0], el[0]) == pytest.approx((0.0, 30.0), abs=1e-9)
    assert az[1] > 0 and el[1] > 30.0  # crosses the centre towards +y, climbing
    half = len(t) // 2
    assert az[half] == pytest.approx(0.0, abs=1e-9) and az[half + 1] < 0 and el[half + 1] > 30.0
    speed = np.linalg.norm(np.diff(r, axis=0), axis=1) / np.diff(t)
    assert np.mean(speed) == pytest.approx(40.0, rel=1e-3)  # equal time steps: mean of |v|
    with pytest.raises(ValueError, match="above the ground"):
        FigureEightOrbit(math.radians(5.0), math.radians(20.0), math.radians(8.0), 40.0, 300.0)


def test_figure_eight_states_wind_no_angle():
    """On the tether-frame attitude a figure-eight turns the heading once each way: no
    angle winds over the period (a loop winds psi once); the kite flies along the path
    nose into the relative air."""
    prob = lk.load_problem(EIGHTS)
    m, p = prob.model, prob.p
    orbit = _eight()
    Y, T, windings = orbit_states(m, p, orbit, samples=128)
    assert windings == {}
    assert T * m.reference_scales(p)[1] == pytest.approx(orbit.period, rel=1e-12)
    expected = orbit.positions(np.arange(128) * orbit.period / 128)
    u = m.control_vector(None, p)
    for k in range(0, 128, 11):
        o = m.evaluate_outputs(k * T / 128, Y[k], u, p)
        # the kite's centre of mass is the bridle (4 m) off the knot, which is on the path
        assert np.linalg.norm(o["position_knot"] - expected[k]) < 1e-6 * 300.0
        # nose into the relative air of the knot: G, 4 m off it, turns with the kite
        # (about 1 rad/s at the ends of the lobes, 40 m/s along the path), so its own
        # flow angles differ by up to |omega| l_b / V ~ 0.05 rad
        assert abs(o["alpha"]) < 0.06 and abs(o["beta"]) < 0.06


def test_crosswind_problems_declare_the_cycle():
    """Both variants: period free in [10, 60] s, the reel speed zero at t = 0, the
    ground-gen kite on one rod with its bridle steering, and the real-system bounds;
    the loop winds the heading once, the figure-eight not at all."""
    loops, eights = lk.load_problem(LOOPS), lk.load_problem(EIGHTS)
    assert dict(loops.ocp.spec.windings) == {"psi": -1} and dict(eights.ocp.spec.windings) == {}
    assert loops.ocp.guess.source == "circle" and eights.ocp.guess.source == "figure_eight"
    for prob in (loops, eights):
        spec = prob.ocp.spec
        assert prob.model.options["attitude"] == "tether" and prob.model.options["n_rods"] == 1
        assert (spec.horizon.lower, spec.horizon.upper) == (10.0, 60.0)
        assert spec.phase_fix == ("reel_out_rate", 0.0)
        assert set(spec.free_controls) == {"reel_out", "bridle_elevation_offset", "bridle_azimuth"}
        bounds = {b.name: (b.lower, b.upper) for b in spec.bounds}
        for name in (
            "reel_out",
            "reel_out_rate",
            "reel_out_acceleration",
            "tension_ground",
            "alpha",
            "beta",
            "altitude",
            "bridle_elevation_offset_rate",
            "bridle_azimuth_rate",
        ):
            assert name in bounds, name
        assert bounds["alpha"][1] < _parameter(prob, "aero.stall_angle")  # below LAKSA's stall
    # the eight lists the loops' bounds again (a list replaces the base's): the same but
    # its minimum altitude
    same = {b.name: (b.lower, b.upper) for b in loops.ocp.spec.bounds}
    other = {b.name: (b.lower, b.upper) for b in eights.ocp.spec.bounds}
    assert same.pop("altitude") == (50.0, math.inf) and other.pop("altitude") == (120.0, math.inf)
    assert same == other


def test_path_crossings_tell_an_eight_from_a_loop_and_a_sweep():
    """A Lissajous figure-eight crosses itself once, at its centre, also when the
    crossing falls on a sample point or between samples; a circle and a sweep flown back
    and forth along one arc, the two passes 1 deg apart, never."""
    t = np.linspace(0.0, 2.0 * np.pi, 1001)
    for shift in (0.0, 0.1):  # the crossing on a sample, then between two
        (hit,) = path_crossings(30.0 * np.sin(t + shift), 30.0 + 10.0 * np.sin(2.0 * (t + shift)))
        assert hit == pytest.approx((0.0, 30.0), abs=1e-6)
    assert path_crossings(30.0 * np.cos(t), 30.0 + 10.0 * np.sin(t)) == []
    assert path_crossings(60.0 * np.sin(t), 40.0 + 20.0 * np.cos(2.0 * t) + 0.5 * np.cos(t)) == []


def test_figure_eight_guess_errors_name_the_key(tmp_path):
    path = tmp_path / "bad.toml"
    text = (data_dir("problems") / f"{EIGHTS}.toml").read_text()
    too_tall = 'half_height = { value = 70.0, unit = "deg" }'
    path.write_text(text.replace('half_height = { value = 10.0, unit = "deg" }', too_tall))
    with pytest.raises(ProblemError, match="half_width"):
        lk.load_problem(path)


def test_loyd_limit_of_the_ground_gen_kite():
    """Loyd's limit from the model's force on the kite held at rest equals the formula
    (2/27) rho A C_L (C_L/C_D)^2 v_w^3 with LAKSA's linear coefficients
    C_X = C_X0 + C_Xa alpha, C_Z = C_Z0 + C_Za alpha (model card) rotated to the wind:
    the scan's best angle lies within one step (0.1 deg) of the formula's, the lift to
    drag ratio at that angle is the formula's, and the powers agree to the scan's
    resolution (0.1 deg steps about a quadratic maximum: about 1e-5, 1e-4 allowed)."""
    prob = lk.load_problem(LOOPS)
    a = np.radians(np.linspace(-5.0, 20.0, 25001))
    cx = _parameter(prob, "aero.Cx0") + _parameter(prob, "aero.Cxalpha") * a
    cz = _parameter(prob, "aero.Cz0") + _parameter(prob, "aero.Czalpha") * a
    cl, cd = -cz * np.cos(a) + cx * np.sin(a), -cx * np.cos(a) - cz * np.sin(a)
    k = np.argmax(cl**3 / cd**2)
    rho, area, v_w = 1.225, 13.0, 15.0
    loyd = 2.0 / 27.0 * rho * area * cl[k] ** 3 / cd[k] ** 2 * v_w**3
    assert cl[k] ** 3 / cd[k] ** 2 == pytest.approx(7.134, rel=1e-3)
    el = math.radians(30.0)
    got = loyd_limit(prob.model, prob.p, elevation=el, alpha_range=(math.radians(-5), math.radians(20)))
    assert got.wind_speed == pytest.approx(v_w, rel=1e-12)
    assert abs(got.angle_of_attack - a[k]) < math.radians(0.1)
    assert got.power == pytest.approx(loyd * math.cos(el) ** 3, rel=1e-4)
    # at the scan's own angle the model's force is the formula's (rounding only)
    a0 = got.angle_of_attack
    cx0 = _parameter(prob, "aero.Cx0") + _parameter(prob, "aero.Cxalpha") * a0
    cz0 = _parameter(prob, "aero.Cz0") + _parameter(prob, "aero.Czalpha") * a0
    ld = (-cz0 * math.cos(a0) + cx0 * math.sin(a0)) / (-cx0 * math.cos(a0) - cz0 * math.sin(a0))
    assert got.lift_to_drag == pytest.approx(ld, rel=1e-9)


def _toy_cycle() -> Trajectory:
    """A kite going round a circle in the window, reeling out over the first 60 %."""
    t = np.linspace(0.0, 10.0, 201)
    s = 2 * np.pi * t / 10.0
    az, el = np.radians(20.0) * np.cos(s), np.radians(30.0) + np.radians(10.0) * np.sin(s)
    r = 300.0 * np.column_stack([-np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])
    reel = np.where(t < 6.0, 4.0, -6.0)
    power = 3000.0 * reel
    return Trajectory(
        tau=t,
        y=np.zeros((len(t), 1)),
        state_names=["x"],
        time_scale=1.0,
        signals={"position_kite": r, "reel_speed": reel, "winch_power": power},
        units={"position_kite": "m", "reel_speed": "m/s", "winch_power": "W"},
    )


def test_wind_window_and_phase_plots(tmp_path):
    """The angles of a known path come back, the phases follow the reel speed, and both
    new panel kinds write a picture; an unknown kind is refused."""
    traj = _toy_cycle()
    az, el = wind_window_angles(traj["position_kite"])
    s = 2 * np.pi * traj.t / 10.0
    assert np.allclose(az, 20.0 * np.cos(s), atol=1e-9)
    assert np.allclose(el, 30.0 + 10.0 * np.sin(s), atol=1e-9)
    assert mean_elevation(traj) == pytest.approx(math.radians(30.0), abs=1e-3)
    mask = reel_out_mask(traj)
    assert mask[traj.t < 6.0].all() and not mask[traj.t > 6.0].any()
    del traj.signals["reel_speed"]
    assert reel_out_mask(traj) is None  # no reel: one plain path, no phases
    panels = [
        Panel("phase_power", ("winch_power",), "power", kind="phase_power"),
        Panel("wind_window", ("position_kite",), "path", kind="wind_window"),
    ]
    files = save_panels(_toy_cycle(), panels, tmp_path)
    assert save_panels(traj, panels[1:], tmp_path / "no_reel")[0].stat().st_size > 5000
    assert [f.name for f in files] == ["phase_power.png", "wind_window.png"]
    assert all(f.stat().st_size > 5000 for f in files)
    with pytest.raises(ValueError, match="panel kind"):
        Panel("x", ("winch_power",), kind="polar")
