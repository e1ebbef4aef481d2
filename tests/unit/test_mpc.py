"""The tracking NMPC on a toy orbit with known answers.

The "orbit" of a damped linear oscillator rests at an equilibrium (x = 0.5 held by a
push of 0.5). The prediction model is then linear and time-invariant, so the periodic
discrete Riccati solution of the terminal cost is the discrete algebraic one, and the
unconstrained NMPC's first decision is the discrete LQR's, whatever its horizon. With
limits on the push and a bound on an output, a closed-loop flight must keep both and
return to the orbit; a QP solver that fails is reported step by step with its fallback.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import scipy.linalg

from laksa_ocp.ocp.flight import FlightOptions, PlantSpec
from laksa_ocp.ocp.mpc import MpcOptions, TrackingMpc
from laksa_ocp.ocp.mpc_flight import mpc_run
from laksa_ocp.ocp.spec import Bound
from laksa_ocp.ocp.tvlqr import LqrOptions
from tests.toy_models import one_dof_model, push_orbit

U_EQ = 0.5  # push holding x = 0.5 at rest
A = np.array([[0.0, 1.0], [-1.0, -0.1]])
B = np.array([[0.0], [1.0]])
WEIGHTS = LqrOptions(
    state_weight=2.0,
    input_weight=0.5,
    state_scales={"x": 1.0, "x_dot": 1.0},
    decision_scales={"push": 1.0},
)
TS = 0.05  # sample time (the toy's time scale is 1 s)
PLANT = FlightOptions(rtol=1e-9, atol=1e-11)


@pytest.fixture(scope="module")
def orbit():
    model = one_dof_model(
        "damped_oscillator", lambda t, y, u: -y[0] - 0.1 * y[1] + u[0], outputs=("x_squared",)
    )
    N, d, T = 5, 3, 4.0
    X = np.zeros((N, 2, d + 1))
    X[:, 0, :] = U_EQ
    return push_orbit(model, X, np.full((N, 1), U_EQ), T, d)


def _controller(orbit, bounds=(), limits=None, **kw) -> TrackingMpc:
    options = MpcOptions(horizon=20, sample_time=TS, weights=WEIGHTS, compiled=False, **kw)
    return TrackingMpc(orbit, options, bounds, limits)


def _discrete_lqr(h: float) -> tuple[np.ndarray, np.ndarray]:
    """DARE of the exact zero-order-hold discretisation with stage costs hQ, hR."""
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * h)
    Ad, Bd = M[:2, :2], M[:2, 2:]
    Qd, Rd = 2.0 * h * np.eye(2), 0.5 * h * np.eye(1)
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Qd, Rd)
    return P, np.linalg.solve(Rd + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def test_terminal_cost_and_first_decision_are_the_discrete_lqr(orbit):
    """Tolerance 2e-5 relative: the prediction model is 2-point Radau IIA collocation
    (order 3), whose one-sample map differs from the exact exponential by O(h^4) ~ 6e-6
    at h = 0.05 (1.5e-6 measured on P)."""
    c = _controller(orbit)
    P, K = _discrete_lqr(c.h)
    assert c.riccati_change <= 1e-9
    for Pi in c.terminal_P:  # time-invariant: the same matrix all along the period
        assert np.allclose(Pi, P, rtol=2e-5, atol=0)
    dx = np.array([0.01, -0.02])
    step = c.step(0.0, np.array([U_EQ, 0.0]) + dx)
    assert step.status == "solved" and step.fallback is None
    assert step.decision == pytest.approx(U_EQ - K @ dx, rel=2e-5)


def test_flight_keeps_decision_limits_and_output_bound_and_returns_to_the_orbit(orbit):
    """Started 0.6 m/s fast, the tracker with the push limited to [-1.5, 2] overshoots to
    x = 0.66; with x^2 <= 0.36 (x <= 0.6, softened) it brakes at the limit instead.
    The bound is imposed at the sampling instants: between them the flown x^2 may pass
    it by O(ts^2) (1e-4 measured with a tighter bound), hence the 1e-3 tolerance."""
    limits = (np.array([-1.5]), np.array([2.0]))
    x0 = np.array([U_EQ, 0.6])
    free = mpc_run(_controller(orbit, limits=limits), 2, x0=x0, options=PLANT)
    assert free.trajectory["x_squared"].max() > 0.36 + 0.05  # the bound matters
    c = _controller(orbit, [Bound("x_squared", upper=0.36)], limits)
    rep = mpc_run(c, 2, x0=x0, options=PLANT)
    tr = rep.trajectory
    assert tr.completed, tr.message
    assert Counter(s.status for s in rep.steps) == {"solved": len(rep.steps)}
    push = np.array([s.decision[0] for s in rep.steps])
    assert np.all((push >= -1.5) & (push <= 2.0))  # hard: within the limits exactly
    assert push.min() == pytest.approx(-1.5)  # and the limit was needed
    assert tr["x_squared"].max() <= 0.36 + 1e-3
    by_label = {v.label.split(" ")[0]: v for v in rep.violations}
    assert by_label["x_squared"].worst <= 1e-3
    # back on the orbit after two periods (8 s; the closed loop decays at ~1/s)
    assert abs(tr["x"][-1] - U_EQ) < 1e-3 and abs(tr["x_dot"][-1]) < 1e-3


def test_failing_qp_solver_is_reported_per_step_and_the_orbit_is_flown(orbit):
    """HPIPM stopped after one interior-point iteration never meets its tolerance: every
    step reports the failure, the first applies the orbit's decision and the later ones
    the shifted plan (here the orbit's too); the flight is not interrupted."""
    c = _controller(orbit, qp_options={"hpipm": {"iter_max": 1, "mode": "robust"}})
    rep = mpc_run(c, 0.25, x0=np.array([U_EQ + 0.1, 0.0]), options=PLANT)
    assert rep.trajectory.completed
    assert len(rep.failed_steps) == len(rep.steps) > 1
    assert all(s.status == "qp_failed: 1 (max_iter)" for s in rep.steps)
    assert rep.steps[0].fallback == "orbit"
    assert {s.fallback for s in rep.steps[1:]} == {"shifted_plan"}
    assert all(s.decision == pytest.approx([U_EQ]) for s in rep.steps)
    assert f"failed steps: {len(rep.steps)}" in rep.summary()


class _FailingQp:
    """A QP solver that reports failure (its solution ignored) after ``ok`` calls."""

    def __init__(self, qp, ok: int):
        self.qp, self.ok, self.calls = qp, ok, 0

    def __call__(self, **kw):
        self.calls += 1
        return self.qp(**kw)

    def stats(self):
        if self.calls <= self.ok:
            return self.qp.stats()
        return {"success": False, "return_status": "infeasible (injected)"}


def test_failed_step_applies_the_previous_plan_for_this_instant(orbit):
    limits = (np.array([0.3]), np.array([0.7]))
    c = _controller(orbit, limits=limits, warm_iterations=1)
    c.qp = _FailingQp(c.qp, ok=1)
    x = np.array([U_EQ, 0.6])
    first = c.step(0.0, x)
    assert first.ok
    planned = c.V[1].copy()
    second = c.step(c.h, x)
    assert second.status == "qp_failed: infeasible (injected)" and second.fallback == "shifted_plan"
    assert second.decision == pytest.approx(np.clip(planned, 0.3, 0.7))


def test_bound_on_an_unknown_name_is_an_error(orbit):
    with pytest.raises(KeyError, match="no_such_signal"):
        _controller(orbit, [Bound("no_such_signal", upper=1.0)])


def test_plant_given_as_record_or_as_keywords_flies_the_same(orbit):
    """``mpc_run(plant=PlantSpec(...))`` and the plant's fields as keywords are one flight."""
    x0 = np.array([U_EQ + 0.1, 0.0])
    by_keywords = mpc_run(_controller(orbit), 0.25, x0=x0, options=PLANT)
    by_record = mpc_run(_controller(orbit), 0.25, plant=PlantSpec(x0=x0, options=PLANT))
    np.testing.assert_array_equal(by_record.trajectory.y, by_keywords.trajectory.y)
    assert by_record.perturbation == by_keywords.perturbation


def test_disturbance_estimate_is_the_one_sample_error_and_skips_an_unconverged_sample(orbit):
    """Switched off (gain 0), a measured state away from the prediction leaves the
    estimate at zero. With gain 1 (the default), the estimate is the measured state minus the model's
    one-sample prediction from the last state and decision; a sample whose collocation
    equations did not converge (residual injected above the tolerance) leaves it as it
    was. Tolerance 1e-9: the same Newton solve, repeated."""
    x0, x1 = np.array([U_EQ + 0.1, 0.0]), np.array([U_EQ + 0.05, -0.3])
    off = _controller(orbit, disturbance_gain=0.0)
    off.step(0.0, x0)
    off.step(off.h, x1)
    assert np.all(off.disturbance == 0.0)
    on = _controller(orbit)
    assert on.options.disturbance_gain == 1.0
    first = on.step(0.0, x0)
    _, lin = on.model.solve_samples(np.array([0.0]), on.h, x0[None, :], first.decision[None, :], iterations=8)
    on.step(on.h, x1)
    np.testing.assert_allclose(on.disturbance, x1 - lin.end[0], rtol=0, atol=1e-9)
    assert np.max(np.abs(on.disturbance)) > 0.01  # the measured state was off the prediction
    kept = on.disturbance.copy()
    solve = on.model.solve_samples

    def unconverged(*args, **kw):
        K, out = solve(*args, **kw)
        out.residual = 1.0
        return K, out

    on.model.solve_samples = unconverged
    on.step(2 * on.h, x1 + 0.1)
    np.testing.assert_array_equal(on.disturbance, kept)
