"""The foresight flight (the best flight knowing the future) on a toy with known answers.

The "orbit" is the free oscillation ``x = sin t`` of ``x'' = -x + push`` (push 0, period
2 pi); the plant adds a resonant force ``0.3 cos t``, which it knows in advance. Without
a push the amplitude grows by 0.15 per unit time (``x = sin t + 0.15 t sin t``), past the
bound ``|x| <= 1.2`` within the first period. A push of ``-0.3 cos t`` cancels the force
exactly: with the push limited to 0.4 the flight tracks the orbit (to the collocation's
accuracy), with 0.05 the net resonant force 0.25 cos t still grows the amplitude by
0.125 per unit time, past the bound after about 1.6: no flight exists.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from laksa_ocp.ocp.flight import FlightOptions
from laksa_ocp.ocp.mpc import MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import mpc_run
from laksa_ocp.ocp.mpc_foresight import (
    fly_with_foresight,
    foresight_orbit,
    foresight_scan,
    foresight_spec,
    peak_limits,
    with_known_parameters,
)
from laksa_ocp.ocp.scheme import collocation_scheme
from laksa_ocp.ocp.spec import Bound, Collocation, Horizon, OcpSpec, Term
from laksa_ocp.ocp.tvlqr import LqrOptions
from tests.toy_models import one_dof_model, push_orbit

FORCE = 0.3
N, D, T = 16, 3, 2 * np.pi
PLANT = FlightOptions(rtol=1e-9, atol=1e-11)


@pytest.fixture(scope="module")
def orbit():
    model = one_dof_model(
        "resonant_oscillator", lambda t, y, u: -y[0] + u[0] + FORCE * ca.cos(t), outputs=("x_squared",)
    )
    s = collocation_scheme(D, "radau").points  # node times in an interval, from 0
    tau = (np.arange(N)[:, None] + s[None, :]) * T / N
    X = np.stack([np.sin(tau), np.cos(tau)], axis=1)
    return push_orbit(model, X, np.zeros((N, 1)), T, D)


@pytest.fixture(scope="module")
def spec():
    return OcpSpec(
        horizon=Horizon(fixed=T),
        objective=(Term("control_regularisation"),),
        free_controls=("push",),
        bounds=(Bound("x", -1.2, 1.2),),
        collocation=Collocation(intervals=N, degree=D),
    )


def test_spec_fixes_the_start_and_bounds_the_decisions(orbit, spec):
    f = foresight_spec(
        orbit, spec, periods=2, intervals_per_period=8, limits=(np.array([-0.4]), np.array([0.3]))
    )
    assert not f.periodic and f.phase_fix is None and not f.waypoints
    assert f.horizon.fixed == pytest.approx(2 * T)
    assert f.collocation.intervals == 16 and f.collocation.degree == D
    assert f.initial == pytest.approx({"x": 0.0, "x_dot": 1.0})
    bounds = {b.name: (b.lower, b.upper) for b in f.bounds}
    assert bounds == {"x": (-1.2, 1.2), "push": (-0.4, 0.3)}
    with pytest.raises(ValueError, match="one entry per decision"):
        foresight_spec(orbit, spec, periods=2, intervals_per_period=8, limits=(np.zeros(2), np.zeros(2)))
    with pytest.raises(ValueError, match="positive integer"):
        foresight_spec(orbit, spec, periods=1.5, intervals_per_period=3, limits=(np.zeros(1), np.zeros(1)))


def test_limits_that_cancel_the_disturbance_track_the_orbit(orbit, spec):
    """Limit 0.4 >= 0.3: the flight exists and stays on the orbit. The deviation left is
    the piecewise-constant push's (16 intervals a period: |push| changes by up to
    0.3 * 2 pi / 16 = 0.12 within an interval; measured RMS ~1e-3), hence 2e-2; the push
    used reaches the force's amplitude 0.3 within that resolution. Each interval
    re-integrated from its node with its push (CVODES) ends within 1e-4 of the next
    node: degree-3 Radau on intervals of 0.39 is accurate to ~1e-6 on this oscillator."""
    r = fly_with_foresight(orbit, spec, limits=(np.array([-0.4]), np.array([0.4])), periods=2)
    assert r.success, r.summary()
    assert r.rms_deviation < 2e-2 and r.max_deviation < 5e-2, r.summary()
    V = r.nodes.V[:, 0]
    assert np.all(np.abs(V) <= 0.4 + 1e-8)
    assert 0.25 <= np.max(np.abs(V)) <= 0.4
    assert r.resimulation_error < 1e-4, r.summary()


def test_limits_too_small_for_the_disturbance_find_no_flight(orbit, spec):
    """Limit 0.05 < 0.3: the resonance leaves the |x| <= 1.2 bound whatever the push
    (after about 1.6 time units at best): IPOPT finds no feasible point."""
    r = fly_with_foresight(orbit, spec, limits=(np.array([-0.05]), np.array([0.05])), periods=2)
    assert not r.success, r.summary()
    assert r.worst, r.summary()
    assert "no flight found" in r.summary()
    assert np.isnan(r.resimulation_error)


def test_scan_in_units_of_the_peak(orbit, spec):
    """``factor`` scales the peaks of ``peaks_of``: an orbit whose push peaks at 0.1 gives
    limits 0.1 x factor; 1x (0.1) is too small, 5x (0.5) enough."""
    ref = push_orbit(orbit.model, orbit.nodes.X, np.full((N, 1), 0.1), T, D)
    lo, hi = peak_limits(ref, 5.0)
    assert lo == pytest.approx([-0.5]) and hi == pytest.approx([0.5])
    small, large = foresight_scan(orbit, spec, [1.0, 5.0], peaks_of=ref, periods=2)
    assert (small.factor, large.factor) == (1.0, 5.0)
    assert not small.success and large.success, (small.summary(), large.summary())
    assert large.peak_used <= 5.0 + 1e-6


def test_nmpc_tracks_the_foresight_plan_within_the_limits(orbit, spec):
    """The foresight flight as the NMPC's reference (``foresight_orbit``): a reference
    that the plant can fly within the limits. Here the controller's model is the plant
    (the force known), so one orbit period (half the plan) completes with every QP solved, every push within
    the limit exactly (hard), and the flight stays within 2e-2 of the plan (decisions
    held over ts = 0.1 against the plan's 16 intervals a period, 0.39 each)."""
    limits = (np.array([-0.4]), np.array([0.4]))
    r = fly_with_foresight(orbit, spec, limits=limits, periods=2)
    plan = foresight_orbit(r, orbit)
    assert plan.period == pytest.approx(2 * T)
    nodes = r.transcription.node_times(r.nodes.T)[:, 0]
    assert np.allclose([plan.x(t) for t in nodes[1:]], r.nodes.X[1:, :, 0], atol=1e-12)
    weights = LqrOptions(state_scales={"x": 1.0, "x_dot": 1.0}, decision_scales={"push": 1.0})
    options = MpcOptions(horizon=20, sample_time=0.1, weights=weights, compiled=False, disturbance_gain=0.0)
    rep = mpc_run(TrackingMpc(plan, options, spec.bounds, limits), 0.5, options=PLANT)
    assert rep.trajectory.completed, rep.summary()
    assert not rep.failed_steps, rep.summary()
    push = np.array([s.decision[0] for s in rep.steps])
    assert np.all(np.abs(push) <= 0.4 + 1e-12)
    assert rep.max_error < 2e-2, rep.summary()


def test_known_parameters_replace_the_models_values():
    model = one_dof_model("oscillator", lambda t, y, u: -y[0] + u[0])
    o = push_orbit(model, np.zeros((2, 2, 4)), np.zeros((2, 1)), 1.0)
    with pytest.raises(KeyError, match="no parameter 'environment.gust_amplitude'"):
        with_known_parameters(o, {"environment.gust_amplitude": 0.1})
    assert with_known_parameters(o, {}).p.shape == (0,)
