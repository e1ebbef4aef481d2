"""Control laws: signals, rates by AD, frozen controls, periods and breakpoints."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.laws.base import LawContext
from laksa_ocp.laws.laksa_kite_flex import LaksaKiteFlexLaw


@pytest.fixture(scope="module")
def point_mass():
    return lk.load_problem("point_mass")


def _controls(model, law, p, tau):
    sym = LawContext(model, ca.SX.sym("tau"), ca.SX.sym("y", model.n_states), ca.SX.sym("z", 0), ca.DM(p))
    f = ca.Function("u", [sym.tau, sym.y], [law.build(sym).u])
    return np.asarray(f(tau, np.zeros(model.n_states))).ravel()


def test_open_loop_rates_are_the_derivatives_of_the_signals(point_mass):
    """reel_out = a sin(w t): its rate control is a w cos(w t), in SI through the scales."""
    m, p = point_mass.model, point_mass.p
    law = lk.OpenLoop({"reel_out": lk.Sinusoid(amplitude=2.0, omega=0.5)})
    L, T, _ = m.reference_scales(p)
    t = 1.3
    u = _controls(m, law, p, t / T)
    assert u[m.control_index("reel_out")] * L == pytest.approx(2.0 * np.sin(0.5 * t), rel=1e-12)
    assert u[m.control_index("reel_out_rate")] * L / T == pytest.approx(1.0 * np.cos(0.5 * t), rel=1e-12)
    # the other controls keep their nominal values
    assert u[m.control_index("lift_coefficient")] == pytest.approx(0.8)
    assert law.period(m, p) == pytest.approx(2 * np.pi / 0.5 / T)


def test_tanh_ramp_and_constant_controls(point_mass):
    m, p = point_mass.model, point_mass.p
    ramp = lk.TanhRamp(initial=0.2, final=1.0, start=2.0, rise=0.5)
    assert float(ca.evalf(ramp(ca.DM(2.0)))) == pytest.approx(0.6)
    law = lk.ConstantControls({"roll_angle": 0.1})
    assert law.frozen_controls(m) == {**m.nominal_controls, "roll_angle": 0.1}
    u = _controls(m, law, p, 0.7)
    assert u[m.control_index("roll_angle")] == pytest.approx(0.1) and u[m.control_index("reel_out_rate")] == 0


def test_open_loop_frozen_controls_follow_its_signals(point_mass):
    """The controls at t = 0 are kept with the law for the signals it holds: a call
    returns its own dict, and a signal replaced is evaluated anew."""
    m = point_mass.model
    law = lk.OpenLoop({"roll_angle": lk.TanhRamp(initial=0.2, final=1.0, start=2.0, rise=0.5)})
    first = law.frozen_controls(m)
    # 0.2 + 0.8 (1 + tanh(-4)) / 2, to round-off
    assert first["roll_angle"] == pytest.approx(0.2 + 0.4 * (1 + np.tanh(-4.0)), rel=1e-14)
    first["roll_angle"] = 99.0
    assert law.frozen_controls(m)["roll_angle"] == pytest.approx(0.2 + 0.4 * (1 + np.tanh(-4.0)), rel=1e-14)
    law.signals["roll_angle"] = lk.Sinusoid(amplitude=0.5, omega=1.0, offset=0.05, phase=np.pi / 2)
    assert law.frozen_controls(m)["roll_angle"] == pytest.approx(0.55, rel=1e-14)
    frozen = law.frozen_controls(m)
    assert frozen == {**m.nominal_controls, "roll_angle": frozen["roll_angle"]}


def test_rate_pid_owns_one_state_per_controlled_input():
    law = lk.RatePID(control="bar_angle", target=lk.Sinusoid(1.0, 1.0), g_i=1, g_p=1, g_d=1)
    assert law.state_names == ("nu",) and law.initial_states() == [0.0]
    with pytest.raises(NotImplementedError):
        lk.RatePID(
            control="bar_angle", target=lk.Sinusoid(1.0, 1.0), g_i=1, g_p=1, g_d=1, derivative_in_rate=True
        )


def test_laksa_figure_of_eight_period_and_kinks():
    """Type 6: period 2 (TL + TC), the steering rate jumps at TC, TC + TL, 2 TC + TL, Tp."""
    law = LaksaKiteFlexLaw(type=6, TL=1.5, TC=1.2, eps_eta=0.3)
    m = lk.build_model("kite_flex")
    assert law.period(m, np.zeros(m.n_parameters)) == pytest.approx(5.4)
    kinks = law.breakpoints(m, np.zeros(m.n_parameters), 0.0, 6.0)
    np.testing.assert_allclose(kinks, [1.2, 2.7, 3.9, 5.4])
    assert law.frozen_controls(m)["bridle_azimuth"] == -0.3
    with pytest.raises(ValueError, match="type"):
        LaksaKiteFlexLaw(type=9)
