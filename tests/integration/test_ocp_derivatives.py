"""The interval-wise exact Hessian and Jacobian IPOPT uses agree with CasADi's AD of the
whole NLP graph (which IPOPT would otherwise use).

Checked on KiteSurf (stiff elastic lines, output bounds on tensions, alpha, beta and
altitude, two objective terms, homotopy tracking) with a free and a fixed horizon, at a
random point near the cold start with random multipliers. Agreement to 1e-9 of the
largest entry: both are exact; the difference is round-off in differently ordered sums.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp import Collocation, Horizon
from laksa_ocp.ocp.collocation import Transcription, guess_from_samples
from laksa_ocp.ocp.problem_setup import sampled_guess


@pytest.fixture(scope="module")
def setup():
    prob = lk.load_problem("kite_surf/optimal_steering")
    ocp = prob.ocp.with_grid(3, 2)
    sample, _ = sampled_guess(prob, ocp)
    return prob, ocp, sample


@pytest.mark.parametrize("free_horizon, degree", [(False, 3), (True, 2)])
def test_structured_derivatives_match_ad_of_the_nlp(setup, free_horizon, degree):
    prob, ocp, sample = setup
    spec = ocp.spec
    if free_horizon:
        T = ocp.horizon_guess_tau * prob.time_scale
        spec = replace(spec, horizon=Horizon(lower=0.5 * T, upper=2 * T, guess=T))
    spec = replace(spec, collocation=Collocation(intervals=3, degree=degree))
    tr = Transcription(prob.model, prob.p, spec)
    g = guess_from_samples(tr, ocp.horizon_guess_tau, sample)
    rng = np.random.default_rng(1)
    w = tr.pack(g) + 1e-3 * rng.standard_normal(tr.n_w)
    P = tr.parameters(0.3, 2.0, tr.pack(g))
    lam_f = 0.7
    lam_g = rng.standard_normal(tr.lbg.size)
    x, p = tr.nlp["x"], tr.nlp["p"]
    lf, lg = ca.MX.sym("lf"), ca.MX.sym("lg", tr.lbg.size)
    lag = lf * tr.nlp["f"] + ca.dot(lg, tr.nlp["g"])
    H_ad = ca.Function("H", [x, p, lf, lg], [ca.triu(ca.hessian(lag, x)[0])])(w, P, lam_f, lam_g)
    J_ad = ca.Function("J", [x, p], [ca.jacobian(tr.nlp["g"], x)])(w, P)
    H = tr.structured_hessian()(w, P, lam_f, lam_g)
    g_val, J = tr.structured_jacobian()(w, P)
    H_ad, J_ad, H, J = (np.asarray(ca.DM(a).full()) for a in (H_ad, J_ad, H, J))
    assert np.max(np.abs(H - H_ad)) <= 1e-9 * np.max(np.abs(H_ad))
    assert np.max(np.abs(J - J_ad)) <= 1e-9 * np.max(np.abs(J_ad))
    g_ad = np.asarray(ca.Function("g", [x, p], [tr.nlp["g"]])(w, P)).ravel()
    np.testing.assert_allclose(np.asarray(g_val).ravel(), g_ad, rtol=0, atol=1e-12 * np.max(np.abs(g_ad)))


@pytest.mark.parametrize("degree", [5, 7])
def test_linear_constraint_jacobian_finite_where_the_model_is_not_at_zero(degree):
    """The linear constraints' constant Jacobian is evaluated once at w = 0, where the
    point-mass model's derivatives are not finite (a zero tether vector). Taken through
    the whole constraint vector, a reverse sweep multiplied them by zero seeds and the
    continuity rows came out NaN from degree 5 on (IPOPT stopped at iteration 0 with
    Invalid_Number_Detected); from their own expressions they are exact. Checked against
    CasADi's AD of the NLP at the cold start (tolerance as above)."""
    prob = lk.load_problem("point_mass/traction_loop")
    ocp = prob.ocp.with_grid(2, degree)
    sample, _ = sampled_guess(prob, ocp)
    tr = Transcription(prob.model, prob.p, ocp.spec)
    w = tr.pack(guess_from_samples(tr, ocp.horizon_guess_tau, sample))
    P = tr.parameters(0.5, 1.0, w)
    _, J = tr.structured_jacobian()(w, P)
    x, p = tr.nlp["x"], tr.nlp["p"]
    J_ad = ca.Function("J", [x, p], [ca.jacobian(tr.nlp["g"], x)])(w, P)
    J, J_ad = (np.asarray(ca.DM(a).full()) for a in (J, J_ad))
    assert np.isfinite(J).all()
    assert np.max(np.abs(J - J_ad)) <= 1e-9 * np.max(np.abs(J_ad))
