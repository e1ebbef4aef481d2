"""KiteSurf against LAKSA's reference numbers and physics checks.

Reference: GNU Octave run of the original LAKSA code (tests/data/kite_surf, see its
README). Tolerances:

* RHS 1e-9 relative (norm-wise): both codes evaluate the same closed-form physics in
  double precision; the mass matrix (eigenvalues 1.6e-5 .. 1.2) costs a few digits, we
  observe 2e-11..6e-11.
* equilibria 1e-8 (LAKSA's Newton stops at |F| < 5e-8 with FD Jacobians).
* eigenvalues 1e-5 relative (LAKSA differentiates by central differences, h = 1e-6).
* trajectories: both runs use rtol 1e-8 / atol 1e-10 (LAKSA: Octave ode15s/ode45,
  ours: CVODES BDF); the global errors of two different integrators at that tolerance
  differ by ~1e-7 after 15 time units, so states are compared to 1e-6 absolute.
"""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from tests.conftest import complex_array, load_reference, sort_eigenvalues

PU, ST = "Example_Pull_Up_KS", "Example_Steering_KS"


@pytest.fixture(scope="module")
def pull_up():
    return lk.load_problem("kite_surf/pull_up")


@pytest.fixture(scope="module")
def steering():
    return lk.load_problem("kite_surf/steering")


@pytest.fixture(scope="module")
def pull_up_eq(pull_up):
    return pull_up.equilibrium()


@pytest.mark.parametrize("case,problem", [(PU, "pull_up"), (ST, "steering")])
def test_rhs_matches_laksa(case, problem, request):
    prob = request.getfixturevalue(problem)
    ref = load_reference("kite_surf", case, "rhs_checks")
    assert len(ref["cases"]) == 3
    for c in ref["cases"]:
        dy = prob.rhs(c["t"], c["y"])
        expected = np.asarray(c["dydt"])
        rel = np.linalg.norm(dy - expected) / np.linalg.norm(expected)
        assert rel < 1e-9, f"tau={c['t']}: relative RHS error {rel:.2e}"


@pytest.mark.parametrize("case,problem", [(PU, "pull_up"), (ST, "steering")])
def test_post_processing_matches_laksa(case, problem, request):
    """Outputs at the RHS check states against LAKSA's Fun_Post_KS (dimensionless)."""
    prob = request.getfixturevalue(problem)
    ref = load_reference("kite_surf", case, "rhs_checks")
    for c in ref["cases"]:
        x = np.asarray(c["y"])
        u = np.asarray(prob.system.controls(c["t"], x, prob.p)).ravel()
        o = prob.model.evaluate_outputs(c["t"], x[:10], u, prob.p, si=False)
        post = c["post_nd"]
        pairs = {
            "position_G": "rk",
            "velocity_G": "vk",
            "acceleration_G": "ak",
            "angular_velocity": "omega",
            "angular_acceleration": "omega_p",
            "aero_force": "FA",
            "aero_moment": "MA",
            "force_B+": "FBP",
            "force_B-": "FBM",
            "force_A+": "FAP",
            "force_A-": "FAM",
            "alpha": "alfa",
            "beta": "beta",
            "elongation_B+": "Elong_p",
            "elongation_B-": "Elong_m",
            "euler_angles": "euler",
        }
        for ours, theirs in pairs.items():
            a, b = np.atleast_1d(o[ours]), np.atleast_1d(np.asarray(post[theirs], float))
            # 1e-8 relative to the vector's magnitude (accelerations inherit the RHS error)
            assert np.max(np.abs(a - b)) <= 1e-8 * max(1.0, np.max(np.abs(b))), ours
        lam = np.array([o["tension_A+"], o["tension_A-"]])
        # the tensions are a small difference of the inertial and applied forces
        # (|a_G|, |F_A| ~ 5 here): compare relative to that scale
        scale = np.max(np.abs(post["FA"]))
        assert np.allclose(lam, post["Lambda"], rtol=0, atol=1e-9 * scale)
        rp = np.asarray(post["Rp"])  # row 1: C+, row 2: B+
        assert np.allclose(o["position_C+"], rp[0], atol=1e-13)
        assert np.allclose(o["position_B+"], rp[1], atol=1e-13)
        # LAKSA's Error0 (Newton-Euler residual, an independent check of the Lagrangian
        # accelerations); these states have angular accelerations ~1e2, so 1e-10 is
        # round-off (~1e-12 relative)
        assert o["newton_euler_error"] < 1e-10
        assert post["Error0"] < 1e-10


def test_equilibrium_pull_up(pull_up, pull_up_eq):
    ref = load_reference("kite_surf", PU, "equilibrium")
    # default: the law frozen at t = 0 with zero rates; within 1e-8 of both LAKSA roots
    assert np.max(np.abs(pull_up_eq.y - ref["u0"])) < 1e-8
    assert np.max(np.abs(pull_up_eq.y - ref["u0_ctr0"])) < 1e-8
    assert pull_up_eq.residual < 1e-10
    # LAKSA's quirk (the pull-up law's rates active at t = 0) reproduces its root exactly
    quirky = pull_up.equilibrium(laksa_quirk=True)
    assert np.max(np.abs(quirky.y - ref["u0"])) < 1e-10
    # the constant-control problem (u_p = 0.5 exactly) gives LAKSA's control-type-0 root
    eq0 = lk.load_problem("kite_surf").equilibrium()
    assert np.max(np.abs(eq0.y - ref["u0_ctr0"])) < 1e-10


def test_equilibrium_outputs_in_si():
    """Constant controls (u_p = 0.5 exactly) against LAKSA's control-type-0 root."""
    ref = load_reference("kite_surf", PU, "equilibrium")["post_dim_ctr0"]
    o = lk.load_problem("kite_surf").equilibrium().outputs
    assert np.allclose(o["position_G"], ref["rk"], rtol=1e-8)
    assert np.allclose(o["tension_A+"], ref["Lambda"][0], rtol=1e-7)  # N
    assert np.allclose(o["aero_force"], ref["FA"], rtol=1e-7, atol=1e-7)  # N
    assert np.isclose(np.degrees(o["alpha"]), ref["alfa"], rtol=1e-8)  # LAKSA prints deg
    assert np.isclose(o["tension_short_line"], 88.0707, rtol=1e-5)  # spec 13.3, 6 digits


def test_eigenvalues_match_laksa(pull_up_eq):
    J = load_reference("kite_surf", PU, "jacobian")["ctr0"]
    ref = sort_eigenvalues(complex_array(J["eig"]["eigenvalues"]))
    ours = sort_eigenvalues(pull_up_eq.eigenvalues)
    assert ours.shape == (10,)
    rel = np.abs(ours - ref) / np.abs(ref)
    assert rel.max() < 1e-5, rel
    assert np.isclose(ours[0].real, 1.3196642315040255, rtol=1e-5) and not pull_up_eq.stable
    # Jacobian entries: FD (LAKSA) vs exact AD
    A = np.asarray(J["J"])
    assert np.max(np.abs(pull_up_eq.jacobian - A)) <= 1e-5 * np.max(np.abs(A))


def test_statespace_and_modes(pull_up_eq):
    ss = pull_up_eq.statespace
    assert ss.nstates == 10 and ss.ninputs == 4
    assert list(ss.state_labels) == pull_up_eq.state_names
    unstable = [m for m in pull_up_eq.modes if not m.stable]
    assert len(unstable) == 1
    names = [n for n, _ in unstable[0].dominant_states]
    assert set(names) <= {"varphi", "eta", "chi"}  # a lateral (antisymmetric) mode
    assert "UNSTABLE" in pull_up_eq.summary()


def test_symmetric_jacobian_decouples(pull_up_eq):
    """At a symmetric state the longitudinal and lateral blocks decouple exactly."""
    A = pull_up_eq.jacobian
    sym, anti = [1, 3, 6, 8], [0, 2, 4, 5, 7, 9]
    assert np.max(np.abs(A[np.ix_(sym, anti)])) == 0.0
    assert np.max(np.abs(A[np.ix_(anti, sym)])) == 0.0


def test_trim_with_bar_turned(pull_up):
    """Asymmetric trim at nu = 2.5 deg (spec 13.3, confirmed in LAKSA to 5e-11)."""
    sym = pull_up.equilibrium()
    eq = pull_up.equilibrium(controls={"power_ratio": 0.5, "bar_angle": np.radians(2.5)}, guess=sym.y)
    expected = [
        -0.0674258379416057,
        0.3132141918041347,
        -0.289670178972993,
        -0.0747541297223328,
        -0.0019881480378643,
    ]
    assert np.max(np.abs(eq.y[:5] - expected)) < 1e-8
    assert np.max(np.abs(eq.y[5:])) < 1e-12
    assert np.isclose(eq.outputs["tension_A+"], 42.16708875, rtol=1e-8)


def test_pull_up_trajectory_matches_laksa(pull_up):
    ref = load_reference("kite_surf", PU, "trajectory")
    tr = pull_up.simulate()
    assert tr.completed and np.isclose(tr.tau[-1], 15.0)
    idx = np.searchsorted(tr.tau, np.asarray(ref["t"]) - 1e-9)
    err = np.abs(tr.y[idx] - np.asarray(ref["state"]))
    assert err.max() < 1e-6, err.max(axis=0)
    # symmetric inputs keep the motion exactly symmetric (phi, eta, chi and rates)
    assert np.max(np.abs(tr.y[:, [0, 2, 4, 5, 7, 9]])) == 0.0
    # SI outputs: leading-line tension against LAKSA's post-processing (N)
    lam_ref = np.asarray(ref["post_dim"]["Lambda"])[:, 0]
    assert np.allclose(tr["tension_A+"][idx], lam_ref, rtol=1e-5)
    assert np.max(tr["newton_euler_error"]) < 1e-11
    assert tr.t[-1] == pytest.approx(15.0 * tr.time_scale)


def test_steering_trajectory_matches_laksa(steering):
    ref = load_reference("kite_surf", ST, "trajectory")
    tr = steering.simulate(end=12.56)
    assert tr.completed and tr.state_names[-1] == "nu"
    idx = np.searchsorted(tr.tau, np.asarray(ref["t"]) - 1e-9)
    err = np.abs(tr.y[idx] - np.asarray(ref["state"]))
    assert err.max() < 1e-6, err.max(axis=0)
    # bar angle in SI (rad) against LAKSA's xc(2) in deg
    nu_ref = np.asarray(ref["post_dim"]["xc"])[:, 1]
    assert np.allclose(np.degrees(tr["bar_angle"][idx]), nu_ref, atol=1e-4)


def test_ad_jacobian_matches_central_differences(pull_up):
    m, p = pull_up.model, pull_up.p
    rng = np.random.default_rng(1)
    y = np.array([0.1, 0.3, -0.05, -0.1, 0.02, 0.01, -0.02, 0.03, 0.05, -0.01])
    u = np.array([0.6, 0.02, 0.01, 0.005])
    from laksa_ocp.stability import jacobians

    A, B = jacobians(m, 1.0, y, u, p)
    h = 1e-6
    for j in rng.choice(10, size=5, replace=False):
        e = np.zeros(10)
        e[j] = h
        fd = (m.rhs(1.0, y + e, u, p) - m.rhs(1.0, y - e, u, p)) / (2 * h)
        # central differences: O(h^2) truncation + O(eps/h) round-off ~ 1e-8 relative
        assert np.allclose(A[:, j], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(A))), j
    for j in range(4):
        e = np.zeros(4)
        e[j] = h
        fd = (m.rhs(1.0, y, u + e, p) - m.rhs(1.0, y, u - e, p)) / (2 * h)
        assert np.allclose(B[:, j], fd, rtol=1e-5, atol=1e-6 * np.max(np.abs(B)))


def test_energy_conserved_without_aero_damping_and_rear_lines():
    """Air density 0, damping 0 and rear lines so long they are slack: only gravity and
    the ideal leading lines act, so T + U is conserved to the integrator tolerance."""
    prob = lk.load_problem("kite_surf")
    prob.parameters = prob.parameters.replace(
        {"environment.air_density": 0.0, "lines.damping_time": 0.0, "lines.trailing_length": 1e3}
    )
    # the kite falls from near the zenith; stop before the lines reach the horizontal
    # (gamma = pi/2, where the coordinates are singular)
    x0 = np.array([0.1, 0.1, 0.2, -0.1, 0.05, 0.3, 0.0, 0.5, 0.5, 0.1])
    opts = lk.SimulationOptions(rtol=1e-11, atol=1e-12)
    tr = prob.simulate(x0=x0, end=1.0, step=0.01, options=opts)
    assert tr.completed
    assert np.all(tr["tension_B+"] == 0) and np.all(tr["tension_B-"] == 0)
    E = tr["kinetic_energy"] + tr["potential_energy"]
    drift = np.max(np.abs(E - E[0])) / np.max(np.abs(tr["kinetic_energy"]))
    # the motion is far from trivial (kinetic energy varies) but E stays constant
    assert np.ptp(tr["kinetic_energy"]) > 0.1 * np.max(tr["kinetic_energy"])
    assert drift < 1e-7, drift


def test_ground_contact_stops_the_run():
    """Open loop the symmetric trim is laterally unstable: a 1e-3 rad nudge in varphi
    grows until the kite hits the ground at the side of the wind window. The run stops
    there with a clear status instead of integrating through the ground."""
    prob = lk.load_problem("kite_surf")
    x0 = prob.equilibrium().y.copy()
    x0[0] += 1e-3
    tr = prob.simulate(x0=x0, end=40.0, step=0.01)
    assert tr.status == "ground_contact"
    assert "ground contact" in tr.message
    assert tr["altitude"][-1] <= 0 < tr["altitude"][-2]
    assert tr.tau[-1] < 40.0 and np.all(np.isfinite(tr.y))
    assert abs(tr["varphi"][-1]) > 0.1  # it did diverge laterally
