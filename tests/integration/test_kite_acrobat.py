"""KiteAcrobat (two-line kite) against LAKSA's reference run of Example_KA.

Reference numbers: ``tests/data/kite_acrobat/Example_KA`` (the original LAKSA code under GNU
Octave 7.3) and the verification tables of the KiteAcrobat physics spec (sections 10.2-10.6,
LAKSA values computed with the same code; quoted inline below).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from conftest import complex_array, load_reference, sort_eigenvalues

import laksa_ocp as lk
from laksa_ocp.dynamics.kite_acrobat import nominal_median_length
from laksa_ocp.laws import ConstantControls, OpenLoop, Sinusoid
from laksa_ocp.registry import build_model
from laksa_ocp.resources import data_dir
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.stability import jacobians
from laksa_ocp.system import System

CASE = ("kite_acrobat", "Example_KA")
COORDS = ["varphi", "gamma", "eta", "theta"]


def ref(name: str) -> dict:
    return load_reference(*CASE, name)


@pytest.fixture(scope="module")
def problem() -> lk.Problem:
    return lk.load_problem("kite_acrobat/example")


@pytest.fixture(scope="module")
def model(problem) -> lk.Model:
    return problem.model


def relnorm(a, b) -> float:
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def outputs_nd(system: System, tau: float, y: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    vals = system.outputs(tau, y, p)
    vals = vals if isinstance(vals, (list, tuple)) else [vals]
    return {n: np.asarray(v, float).ravel() for n, v in zip(system.model.output_names, vals, strict=True)}


# --- parameters and problem ---------------------------------------------------------------


def test_parameters_match_laksa_dimensionless_set(problem, model):
    # The SI defaults must reproduce LAKSA's dimensionless set (params.json PND); the
    # groups are products/quotients of the SI values, so agreement is to round-off (1e-15).
    pnd = ref("params")["PND"]
    L, T, F = model.reference_scales(problem.p)
    P = problem.parameters
    assert L == 200.0 and F == pytest.approx(4.0 * 9.81, rel=1e-15)
    assert P["environment.air_density"] * P["kite.area"] * L / (2 * P["kite.mass"]) == pytest.approx(
        pnd["Kite"]["mu"], rel=1e-15
    )
    assert P["aero.reference_speed"] / math.sqrt(9.81 * L) == pytest.approx(pnd["Aero"]["vt"], rel=1e-15)
    assert P["lines.YA"] / L == pytest.approx(pnd["Tether"]["YA"], rel=1e-15)
    # nominal median length = LAKSA's l0 = sqrt(1 - yA^2) for the default kite
    u = model.control_vector({}, problem.p)
    assert u[0] == pytest.approx(math.sqrt(1 - pnd["Tether"]["YA"] ** 2), rel=1e-15)
    assert nominal_median_length(L, P["lines.YA"]) / L == pytest.approx(u[0], rel=1e-15)
    # the example's law: delta1 and Omega_delta in LAKSA's scaling
    ctl = problem.system.controls(0.0, np.zeros(8), problem.p)
    assert float(ctl[3]) == pytest.approx(pnd["Ctr"]["delta1"] * pnd["Ctr"]["Om_delta"], rel=1e-14)
    assert problem.tau_grid() == pytest.approx(np.asarray(ref("trajectory_lagrange")["t"]), abs=1e-14)


# --- (a) right-hand side ----------------------------------------------------------------------


def test_rhs_matches_laksa_at_reference_states(problem):
    # LAKSA's Lagrangian RHS at the three states of rhs_checks.json (example law active).
    # Both are exact evaluations of the same equations; measured <= 8e-13 (norm-wise). The
    # mass matrix has cond ~ 4e4, so 1e-9 leaves room for round-off but not for a wrong term.
    for case in ref("rhs_checks")["cases"]:
        g = problem.rhs(case["t"], np.asarray(case["y"]))
        assert relnorm(g, case["dydt_lagrange"]) < 1e-9, case["t"]


# Spec section 10.5: state u and time tau, all three LAKSA control types x both wind types,
# LAKSA Lagrangian accelerations (16 digits).
SPEC_Y = np.array([0.1, 0.45, -0.05, -0.25, 0.02, -0.03, 0.04, 0.05])
SPEC_TAU = 1.3
SPEC_QDD = {
    (0, "uniform"): [
        -1.511608946585937e01,
        -7.880928376734108e-01,
        -8.219797495580215e00,
        2.132235323515420e01,
    ],
    (0, "shear_gust"): [
        -7.312225338514880e00,
        6.477896665855708e-01,
        -3.916014517640448e00,
        -1.559211364523593e02,
    ],
    (1, "uniform"): [
        -8.690833414064819e01,
        3.050927864404249e00,
        -4.718740807465200e01,
        -1.371162299340942e02,
    ],
    (1, "shear_gust"): [
        -1.035459575144779e02,
        4.943831572643985e00,
        -5.609508965913228e01,
        -3.702989443897980e02,
    ],
    (2, "uniform"): [
        -8.800276687075741e01,
        3.400503366878169e00,
        -4.772666146119393e01,
        -1.814810066935647e02,
    ],
    (2, "shear_gust"): [
        -1.048483919930247e02,
        5.390839401477418e00,
        -5.673618350456995e01,
        -4.282614470989291e02,
    ],
}
SPEC_P = {
    0: [-1.253289486167130e-02, -3.094083882831025e-02, 3.194705002878638e-02, -3.248898987987329e-04],
    1: [-3.775750730227893e-02, -2.958360114984181e-02, 8.498335689951919e-02, -3.028849973896692e-04],
    2: [-3.812081859590708e-02, -2.986855846635303e-02, 8.580176196590419e-02, -3.023738190150452e-04],
}


def laksa_law(ctrl_type: int) -> lk.ConstantControls | OpenLoop:
    """LAKSA's control types in SI: 0 none, 1 steering, 2 steering + median-length wave."""
    if ctrl_type == 0:
        return ConstantControls()
    steer = Sinusoid(amplitude=math.radians(8.0), omega=0.1)
    if ctrl_type == 1:
        return OpenLoop({"delta": steer})
    wave = Sinusoid(amplitude=1.0, omega=0.31, offset=nominal_median_length(200.0, 2.9))
    return OpenLoop({"delta": steer, "median_length": wave})


@pytest.mark.parametrize(("ctrl_type", "wind"), sorted(SPEC_QDD))
def test_rhs_all_control_and_wind_types(problem, ctrl_type, wind):
    # Spec 10.5 (LAKSA numbers): exercises the rheonomic median-length terms (type 2) and the
    # shear/gust wind. Exact evaluations both sides; measured <= 7e-13 component-wise
    # relative, 1e-10 allows round-off through the ill-conditioned mass matrix.
    system = System(build_model("kite_acrobat", wind=wind), laksa_law(ctrl_type))
    g = system.evaluate_rhs(SPEC_TAU, SPEC_Y, problem.p)
    np.testing.assert_allclose(g[:4], SPEC_Y[4:], rtol=0, atol=0)
    np.testing.assert_allclose(g[4:], SPEC_QDD[ctrl_type, wind], rtol=1e-10)
    out = outputs_nd(system, SPEC_TAU, SPEC_Y, problem.p)
    # generalised momenta: a product of the mass matrices with the rates, 1e-13 relative
    np.testing.assert_allclose(out["momentum"], SPEC_P[ctrl_type], rtol=1e-13)


def test_implicit_form_consistent_with_ode(problem, model):
    # E(y) ydot = f at the reference states: identical equations, one solved; round-off only.
    for case in ref("rhs_checks")["cases"]:
        u = np.asarray(problem.system.controls(case["t"], np.asarray(case["y"]), problem.p)).ravel()
        E, f = model.implicit(case["t"], case["y"], u, problem.p)
        ydot = model.rhs(case["t"], np.asarray(case["y"]), u, problem.p)
        f = np.asarray(f).ravel()
        assert np.linalg.norm(np.asarray(E) @ ydot - f) <= 1e-12 * np.linalg.norm(f)


# --- (b) no-control equilibrium and its eigenvalues -----------------------------------------


def test_no_control_equilibrium_and_eigenvalues(problem):
    eq = problem.equilibrium()  # default: law frozen at tau = 0 with zero rates
    E = ref("equilibrium")
    # Same Newton root as LAKSA's u0_ctr0 (its residual 1.3e-15): measured 1e-16. 1e-8 is the
    # LAKSA Newton tolerance level (5e-12 on forces over a Jacobian of order 1e-3..1).
    np.testing.assert_allclose(eq.y, E["u0_ctr0"], rtol=0, atol=1e-8)
    assert eq.residual <= 1e-11
    assert eq.stable
    # LAKSA's eigenvalues come from a central-difference Jacobian (dh = 1e-6: error
    # O(dh^2) + O(eps/dh)); ours from the exact AD Jacobian. Measured <= 1.7e-10 relative;
    # 1e-8 keeps a factor 50 margin (the brief's 1e-5 would hide a wrong damping term).
    lam_ref = sort_eigenvalues(complex_array(ref("jacobian")["ctr0"]["eig"]["eigenvalues"]))
    lam = sort_eigenvalues(eq.eigenvalues)
    assert np.max(np.abs(lam - lam_ref) / np.abs(lam_ref)) < 1e-8
    J_ref = np.asarray(ref("jacobian")["ctr0"]["J"])
    assert np.max(np.abs(eq.jacobian - J_ref)) < 1e-8 * np.max(np.abs(J_ref))
    # the [expected] table of the problem file agrees with the reference data
    assert problem.expected["equilibrium_gamma"] == E["u0_ctr0"][1]
    assert eq.y[1] == pytest.approx(problem.expected["equilibrium_gamma"], abs=1e-8)
    assert eq.eigenvalues[0].real == pytest.approx(problem.expected["slowest_eigenvalue"], rel=1e-8)


def test_default_problem_equilibrium_from_trim_guess():
    # load_problem("kite_acrobat"): default parameters, nominal constant controls, full
    # 8-state Newton from model.trim_guess. Root as above (exact Newton: 1e-12).
    prob = lk.load_problem("kite_acrobat")
    eq = prob.equilibrium()
    np.testing.assert_allclose(eq.y, ref("equilibrium")["u0_ctr0"], rtol=0, atol=1e-12)
    assert np.all(np.isfinite(prob.model.rhs(0.0, np.asarray(prob.model.trim_guess), eq.controls, prob.p)))


# Spec 10.2: LAKSA post-processing at the no-control equilibrium (dimensionless/SI).
def test_equilibrium_outputs_match_spec(problem):
    eq = problem.equilibrium()
    o = eq.outputs  # SI
    # closed forms / projections of exact quantities: 1e-9 relative covers the 10-12 digits
    # quoted by the spec
    assert o["tension_A+"] == pytest.approx(1.115813796287512 * 39.24, rel=1e-9)
    assert o["tension_A-"] == pytest.approx(o["tension_A+"], rel=1e-12)
    np.testing.assert_allclose(o["force_A+"], [17.0235829709, -0.6348757338, 40.3345995113], rtol=1e-9)
    np.testing.assert_allclose(o["aero_force"], [-34.0471659419, 0, -119.9091990227], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(o["aero_moment"], [0, 17.6649502240, 0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(o["position_G"], [-78.7734437766, 0, -186.1219719230], rtol=1e-10, atol=1e-9)
    assert math.degrees(o["alpha"]) == pytest.approx(7.7462859751, rel=1e-10)
    np.testing.assert_allclose(np.degrees(o["euler_angles"]), [0, 7.7462859751, 0], rtol=1e-10, atol=1e-12)
    assert o["line_length_A+"] == pytest.approx(200.0, rel=1e-14)
    assert o["newton_euler_error"] < 1e-11


# Spec 10.4: asymmetric trims at constant delta (LAKSA's residual polished by Newton).
@pytest.mark.parametrize(
    ("delta_deg", "x_ref"),
    [
        (2.0, [3.143521374956589e-3, 0.3993947144765675, -3.897260299131379e-3, -0.2641818752360225]),
        (5.0, [7.889683553000118e-3, 0.3994877403491230, -9.721663401787012e-3, -0.2641979665941258]),
    ],
)
def test_asymmetric_trims(problem, delta_deg, x_ref):
    eq = problem.equilibrium(controls={"delta": math.radians(delta_deg)})
    # same equations, exact Newton both sides: 1e-10 absolute (angles of order 1e-3..0.4)
    np.testing.assert_allclose(eq.y[:4], x_ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(eq.y[4:], 0, atol=1e-14)
    assert eq.stable


# --- (c) LAKSA's equilibrium quirk ------------------------------------------------------------


def test_laksa_quirk_equilibrium(problem):
    E = ref("equilibrium")
    eq = problem.equilibrium(laksa_quirk=True)
    # LAKSA's Equilibrium_KA: rates of the law kept (delta_dot(0) = delta1 Omega_delta),
    # unknowns gamma, theta at zero momenta, varphi = eta = 0. Same equations and root
    # (LAKSA's |F| = 1.06e-12): measured 1e-12; 1e-8 as LAKSA's Newton tolerance level.
    np.testing.assert_allclose(eq.y[:4], E["u0"][:4], rtol=0, atol=1e-8)
    assert abs(eq.y[1] - E["u0_ctr0"][1]) > 1e-7  # the quirk is resolved (shift 3.8e-7)
    assert eq.controls[problem.model.control_index("delta_rate")] > 0.06
    # the rates solved for are those of zero momenta (LAKSA then returns zero rates)
    p_out = problem.model.evaluate_outputs(0.0, eq.y, eq.controls, problem.p, si=False)["momentum"]
    np.testing.assert_allclose(p_out, 0, atol=1e-11)
    # the example's initial state is this equilibrium with zero rates, as in LAKSA
    x0 = problem.initial_state()
    np.testing.assert_allclose(x0[:4], eq.y[:4], rtol=0, atol=1e-8)
    np.testing.assert_array_equal(x0[4:], 0)
    assert problem.expected["quirk_equilibrium_gamma"] == E["u0"][1]


def test_rhs_at_quirky_initial_state(problem):
    # LAKSA's RHS at its u0 with the law at tau = 0 is not zero (lateral kick of
    # delta_dot(0) != 0): rhs_lagrange_at_u0 ~ [0 0 0 0 -69.7 -0.0083 -34.7 -5.03].
    # Exact evaluation both sides: 1e-9 relative (norm-wise), as test (a).
    E = ref("equilibrium")
    assert relnorm(problem.rhs(0.0, np.asarray(E["u0"])), E["rhs_lagrange_at_u0"]) < 1e-9


# --- (d) example trajectory -----------------------------------------------------------------


# Spec 10.6: tight reference solution of the example (Octave ode45 RelTol 1e-9 on LAKSA,
# confirmed by DOP853 rtol 1e-12), printed with 10 significant digits (fewer for small rates).
SPEC_TRAJ = {
    2.25: [2.648949758e-01, 3.801306244e-01, 2.150286348e-02, -2.587347624e-01,
           -1.285221753e-01, 8.40783168e-03, -4.276232312e-02, -3.7619e-05],
    4.50: [2.932144445e-02, 3.982379158e-01, -3.703274869e-02, -2.635772467e-01,
           -5.714439484e-02, 4.09603609e-03, 9.65619844e-03, -1.39419024e-03],
    6.75: [-1.797543405e-01, 4.044074192e-01, -3.278170774e-02, -2.651224186e-01,
           -8.046361122e-02, -4.28533352e-03, 3.98153884e-03, 1.64297324e-03],
    9.00: [-2.160998976e-01, 3.906772408e-01, 2.076576612e-03, -2.602886000e-01,
           5.415402361e-02, -1.56123611e-03, 2.674270614e-02, 5.8302e-04],
}  # fmt: skip


@pytest.fixture(scope="module")
def trajectory(problem) -> lk.Trajectory:
    return problem.simulate()  # CVODES rtol 1e-10, atol 1e-12 (problem file)


def test_example_trajectory(problem, trajectory):
    T = ref("trajectory_lagrange")
    assert trajectory.completed
    np.testing.assert_allclose(trajectory.tau, T["t"], atol=1e-14)
    X = np.asarray(T["state"])
    np.testing.assert_array_equal(trajectory.y[0], X[0])
    # LAKSA's run is ode45 with RelTol 1e-3 / AbsTol 1e-6; its steps are limited by the fast
    # lateral mode (-111), so its actual error is far below 1e-3: against our tight run it
    # deviates by at most 1.8e-7 rad in the angles and 3.4e-6 in the rates (worst at tau
    # 6.75). Tolerances 1e-6 (angles) and 1e-5 (rates, of order 0.1) bound that error of the
    # reference, not ours.
    np.testing.assert_allclose(trajectory.y[:, :4], X[:, :4], rtol=0, atol=1e-6)
    np.testing.assert_allclose(trajectory.y[:, 4:], X[:, 4:], rtol=0, atol=1e-5)
    # Against the spec's tight LAKSA solution: our run (rtol 1e-10) agrees to 3e-10, the
    # rounding of the table (10 significant digits, fewer for the small rates: up to 5e-10
    # absolute). Tolerance 2e-9.
    for tau, x in SPEC_TRAJ.items():
        k = int(round(tau / problem.tau_step))
        np.testing.assert_allclose(trajectory.y[k], x, rtol=0, atol=2e-9, err_msg=f"tau = {tau}")
    # and the final state stored in the problem's [expected] table (LAKSA's coarse run)
    np.testing.assert_allclose(trajectory.y[-1], problem.expected["final_state"], atol=1e-5)


def test_trajectory_post_processing_in_si(problem, trajectory):
    # Spec 10.6, physical post-processing at tau = 9 (t = 40.637128 s), tight LAKSA
    # solution; quoted to 7-8 digits, so 1e-6 relative (ours converged to 1e-10).
    o = {k: v[-1] for k, v in trajectory.signals.items()}
    assert trajectory.t[-1] == pytest.approx(40.637128, rel=1e-7)
    np.testing.assert_allclose(o["position_G"], [-79.592797, -4.833810, -185.695146], rtol=1e-6)
    np.testing.assert_allclose(np.degrees(o["euler_angles"]), [-12.412495, 7.470748, 0.110956], atol=2e-6)
    assert math.degrees(o["alpha"]) == pytest.approx(7.662729, abs=2e-6)
    assert math.degrees(o["beta"]) == pytest.approx(0.796316, abs=2e-6)
    assert np.linalg.norm(o["force_A+"]) == pytest.approx(50.749512, rel=1e-6)
    assert np.linalg.norm(o["force_A-"]) == pytest.approx(42.030196, rel=1e-6)
    assert o["line_length_A+"] == pytest.approx(199.677768, rel=1e-8)
    assert o["line_length_A-"] == pytest.approx(200.321714, rel=1e-8)
    # tension ranges over the 41 samples (units of m g, 6 digits): includes the tau = 0 kick
    mg = 39.24
    lam_p, lam_m = trajectory["tension_A+"] / mg, trajectory["tension_A-"] / mg
    assert (lam_p.min(), lam_p.max()) == pytest.approx((1.011782, 1.750591), abs=2e-6)
    assert (lam_m.min(), lam_m.max()) == pytest.approx((0.981621, 1.302348), abs=2e-6)


def test_example_trajectory_converged(problem, trajectory):
    # Convergence check of our own run: rtol 1e-12 vs the problem's 1e-10; measured 3e-10
    # (the theta rate), tolerance 1e-9.
    tight = problem.simulate(options=SimulationOptions(rtol=1e-12, atol=1e-14))
    np.testing.assert_allclose(tight.y, trajectory.y, rtol=0, atol=1e-9)


# --- (e) generalised momenta (Hamiltonian formulation) --------------------------------------


def test_momenta_and_their_rates_match_laksa_hamiltonian(problem):
    # rhs_checks: w = From_Lag2Ham_KA(t, y) and LAKSA's Hamiltonian RHS at w. Our momenta
    # dT/dqdot and dp/dt = Q + dL/dq from the Lagrangian model: exact evaluations, measured
    # 6e-17 absolute for p and 2e-13 relative for dp/dt; tolerances 1e-13 / 1e-10.
    for case in ref("rhs_checks")["cases"]:
        t, y = case["t"], np.asarray(case["y"])
        out = outputs_nd(problem.system, t, y, problem.p)
        np.testing.assert_allclose(out["momentum"], case["w_hamilton"][4:], rtol=0, atol=1e-13)
        pdot = np.asarray(case["dwdt_hamilton"][4:])
        assert np.max(np.abs(out["momentum_rate"] - pdot)) < 1e-10 * np.max(np.abs(pdot))


def test_momenta_along_laksa_hamiltonian_run(problem):
    # trajectory_hamilton.json: LAKSA's second run integrates (q, p); the file has both p and
    # the rates converted back with From_Ham2Lag_KA at each time. Our momenta at LAKSA's
    # (tau, q, qdot) must return LAKSA's p: an algebraic round trip through a mass matrix
    # with cond 4e4, so 1e-12 absolute (p of order 1e-2).
    H = ref("trajectory_hamilton")
    W, Y = np.asarray(H["state_hamilton"]), np.asarray(H["state_lagrange"])
    for tau, w, y in zip(H["t"], W, Y, strict=True):
        p = outputs_nd(problem.system, tau, y, problem.p)["momentum"]
        np.testing.assert_allclose(p, w[4:], rtol=0, atol=1e-12)
    # the Hamiltonian run's initial momenta are M_sc xc_dot (rates zero, delta_dot(0) != 0)
    np.testing.assert_allclose(
        outputs_nd(problem.system, 0.0, np.asarray(H["state_lagrange"][0]), problem.p)["momentum"],
        H["w0"][4:],
        atol=1e-15,
    )


# --- (f) energy: conservation and power balance -----------------------------------------------


def test_energy_conserved_without_aero_and_fixed_lines(problem, model):
    # air density 0 (no aerodynamics) and constant, asymmetric line lengths (delta = 3 deg):
    # a conservative pendulum; the Hamiltonian (= T + U) is constant. From the equilibrium
    # with a 0.05 perturbation of every state, 1.5 time units (6.8 s: the kite falls 80 m and
    # tumbles in pitch; longer runs reach the c(gamma) = 0 singularity) with CVODES at rtol
    # 1e-11: measured relative drift 6e-11 of |H|; tolerance 1e-8.
    p = problem.parameters.replace({"environment.air_density": 0.0}).vector()
    system = System(model, ConstantControls({"delta": math.radians(3.0)}))
    x0 = np.asarray(ref("equilibrium")["u0_ctr0"]) + np.asarray(ref("rhs_checks")["cases"][0]["perturbation"])
    tau = np.linspace(0.0, 1.5, 31)
    tr = simulate(system, p, x0, tau, SimulationOptions(rtol=1e-11, atol=1e-13))
    assert tr.completed
    H = tr["hamiltonian"]
    np.testing.assert_allclose(H, tr["kinetic_energy"] + tr["potential_energy"], rtol=1e-13)
    assert np.max(np.abs(H - H[0])) < 1e-8 * abs(H[0])
    assert np.ptp(tr["kinetic_energy"]) > 0.1 * abs(H[0])  # it does move


def power_balance(system: System, tau: float, y: np.ndarray, p: np.ndarray) -> tuple[float, float]:
    """(dE/dtau by AD along the motion, power of aero + line forces), dimensionless."""
    model = system.model
    ys, us = ca.SX.sym("y", 8), ca.SX.sym("u", 6)
    T, U = model.energy(tau, ys, us, p)
    dE = ca.Function("dE", [ys, us], [ca.jacobian(T + U, ca.vertcat(ys, us))])
    u = np.asarray(system.controls(tau, y, p)).ravel()
    ydot = system.evaluate_rhs(tau, y, p)
    udot = np.r_[u[2:6], 0.0, 0.0]  # E depends on (l, delta, their rates) only
    rate = float(np.asarray(dE(y, u)).ravel() @ np.r_[ydot, udot])
    o = outputs_nd(system, tau, y, p)
    power = o["aero_force"] @ o["velocity_G"] + o["aero_moment"] @ o["angular_velocity"]
    for s in ("A+", "A-"):
        v_att = o["velocity_G"] + np.cross(o["angular_velocity"], o[f"position_{s}"] - o["position_G"])
        power += o[f"force_{s}"] @ v_att
    return rate, power


@pytest.mark.parametrize("air", [True, False])
def test_power_balance_with_moving_lines(problem, model, air):
    # With moving lines the energy changes by the work of the line tensions (recovered from
    # Newton's law) and of the aerodynamic force and moment:
    # dE/dt = F_A.v_G + M_A.omega + sum F_A+-.v_A+-. LAKSA control type 2 (both l and delta
    # move) at the spec's irregular state; exact identities, 1e-10 relative.
    p = problem.p if air else problem.parameters.replace({"environment.air_density": 0.0}).vector()
    system = System(model, laksa_law(2))
    rate, power = power_balance(system, SPEC_TAU, SPEC_Y, p)
    assert abs(power) > 1e-3
    assert rate == pytest.approx(power, rel=1e-10)


# --- (g) AD Jacobian ------------------------------------------------------------------------


def test_ad_jacobian_vs_central_differences(problem, model):
    # At a non-equilibrium reference state with the law's controls: dg/dy and dg/du of the
    # exact AD Jacobian vs central differences (h = 1e-6: truncation ~1e-12 x g''',
    # round-off ~1e-12 x |g|/h). Measured 5e-9 (d/dy) and 2e-9 (d/du) of max|J|; tolerance 1e-7.
    case = ref("rhs_checks")["cases"][1]
    t, y = case["t"], np.asarray(case["y"])
    u = np.asarray(problem.system.controls(t, y, problem.p)).ravel()
    A, B = jacobians(model, t, y, u, problem.p)
    h = 1e-6
    for M, x, f in (
        (A, y, lambda v: model.rhs(t, v, u, problem.p)),
        (B, u, lambda v: model.rhs(t, y, v, problem.p)),
    ):
        fd = np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(x.size)])
        assert np.max(np.abs(M - fd)) < 1e-7 * np.max(np.abs(M))


def test_closed_loop_jacobian_at_quirky_state_matches_laksa(problem):
    # jacobian.json "example": LAKSA's central-difference Jacobian (dh = 1e-6) of the
    # Lagrangian RHS at u0 with the steering law at tau = 0. Away from equilibrium the RHS is
    # large (lateral accelerations ~70), so the differences carry round-off
    # ~1e-12 |g| / dh ~ 1e-4 absolute (our own central differences differ from AD by 2.5e-5):
    # measured 7e-5 absolute = 8e-9 of max|J| (8.7e3); tolerance 1e-7 of max|J|. The
    # eigenvalues inherit that noise: measured 5.6e-7 relative, tolerance 1e-5.
    Jd = ref("jacobian")["example"]
    x = ca.SX.sym("x", 8)
    A = np.asarray(
        ca.Function("A", [x], [ca.jacobian(problem.system.rhs(Jd["t"], x, problem.p), x)])(Jd["x"])
    )
    J_ref = np.asarray(Jd["J"])
    assert np.max(np.abs(A - J_ref)) < 1e-7 * np.max(np.abs(J_ref))
    lam = sort_eigenvalues(np.linalg.eigvals(A))
    lam_ref = sort_eigenvalues(complex_array(Jd["eig"]["eigenvalues"]))
    assert np.max(np.abs(lam - lam_ref) / np.abs(lam_ref)) < 1e-5


# --- (h) symmetry -----------------------------------------------------------------------------


def test_symmetric_inputs_keep_symmetric_motion(problem, model):
    # delta = 0 with a pumping median length (LAKSA type-2 wave without steering) from a
    # symmetric but perturbed state: varphi, eta and their rates stay zero (exactly, up to
    # round-off of the zero lateral accelerations: 1e-13).
    wave = Sinusoid(amplitude=1.0, omega=0.31, offset=nominal_median_length(200.0, 2.9))
    system = System(model, OpenLoop({"median_length": wave}))
    x0 = np.array([0.0, 0.42, 0.0, -0.3, 0.0, 0.02, 0.0, -0.05])
    tr = simulate(system, problem.p, x0, np.linspace(0, 3.0, 13), SimulationOptions(rtol=1e-10, atol=1e-12))
    assert tr.completed
    lateral = tr.y[:, [0, 2, 4, 6]]
    assert np.max(np.abs(lateral)) < 1e-13
    assert np.ptp(tr.y[:, 1]) > 1e-3  # the longitudinal motion is not trivial


def test_mirrored_steering_gives_mirrored_motion(problem, model, trajectory):
    # delta -> -delta and (varphi, eta) -> -(varphi, eta) is the y_E mirror: the steered
    # trajectory must mirror the example's. Same integrator settings on mirrored data:
    # agreement to the integration tolerance (1e-10 relative), 1e-8 absolute.
    law = OpenLoop({"delta": Sinusoid(amplitude=-math.radians(8.0), omega=0.1)})
    x0 = problem.initial_state() * np.array([-1, 1, -1, 1, -1, 1, -1, 1])
    tr = simulate(System(model, law), problem.p, x0, trajectory.tau, problem.sim_options)
    mirror = np.array([-1, 1, -1, 1, -1, 1, -1, 1])
    np.testing.assert_allclose(tr.y * mirror, trajectory.y, rtol=0, atol=1e-8)
    np.testing.assert_allclose(tr["tension_A+"], trajectory["tension_A-"], rtol=1e-7)


# --- (i) post-processed outputs vs LAKSA ----------------------------------------------------

# LAKSA post field -> (our output, reshape); all dimensionless
POST_MAP = {
    "rk": "position_G",
    "vk": "velocity_G",
    "ak": "acceleration_G",
    "euler": "euler_angles",
    "omega": "angular_velocity",
    "omega_p": "angular_acceleration",
    "FAP": "force_A+",
    "FAM": "force_A-",
    "MAP": "moment_A+",
    "MAM": "moment_A-",
    "FA": "aero_force",
    "MA": "aero_moment",
    "alfa": "alpha",
    "beta": "beta",
    "LP": "line_length_A+",
    "LM": "line_length_A-",
}


def compare_post(out: dict[str, np.ndarray], post: dict, row: int | None, tol: float) -> None:
    for lk_name, ours in POST_MAP.items():
        a = np.asarray(post[lk_name], float)
        a = a[row] if row is not None else a.ravel()
        scale = max(np.max(np.abs(a)), 1e-3)
        assert np.max(np.abs(out[ours] - a)) <= tol * scale, lk_name
    lam = np.asarray(post["Lambda"], float)
    lam = lam[row] if row is not None else lam.ravel()
    np.testing.assert_allclose([out["tension_A+"][0], out["tension_A-"][0]], lam, rtol=tol)
    R = np.asarray(post["RBE"], float)
    R = R[row].reshape(3, 3, order="F") if row is not None else R
    np.testing.assert_allclose(out["rotation_BE"].reshape(3, 3), R, atol=1e-14)


def test_outputs_match_laksa_post_processing_at_reference_states(problem):
    # Fun_Post_KA at the rhs_checks states, at the example's u0 (law at tau = 0: the kick,
    # beta = 21.7 deg, Lambda = (1.75, 0.98)) and along LAKSA's trajectory (evaluated at
    # LAKSA's own states, so no integration error enters). Exact evaluations; the tensions
    # and accelerations go through the mass-matrix solve: measured <= 2e-12 relative to the
    # largest component; tolerance 1e-9.
    for case in ref("rhs_checks")["cases"]:
        out = outputs_nd(problem.system, case["t"], np.asarray(case["y"]), problem.p)
        compare_post(out, case["post_nd"], None, 1e-9)
        assert out["newton_euler_error"][0] < 1e-11
    E = ref("equilibrium")
    compare_post(outputs_nd(problem.system, 0.0, np.asarray(E["u0"]), problem.p), E["post_nd"], None, 1e-9)
    T = ref("trajectory_lagrange")
    for k in (0, 7, 23, 40):
        out = outputs_nd(problem.system, T["t"][k], np.asarray(T["state"][k]), problem.p)
        compare_post(out, T["post_nd"], k, 1e-9)


def test_si_outputs_match_laksa_dimensional_post_processing(problem, model):
    # post_dim (Flag_Dim = 1) at the example's u0: SI forces/lengths/velocities, angles in
    # degrees; LAKSA leaves Lambda in units of m g (its quirk), ours are in N.
    E = ref("equilibrium")
    x = np.asarray(E["u0"])
    u = np.asarray(problem.system.controls(0.0, x, problem.p)).ravel()
    o = model.evaluate_outputs(0.0, x, u, problem.p)
    d = E["post_dim"]
    np.testing.assert_allclose(o["position_G"], d["rk"], rtol=1e-12)
    np.testing.assert_allclose(o["velocity_G"], d["vk"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(o["force_A+"], d["FAP"], rtol=1e-9)
    np.testing.assert_allclose(o["aero_moment"], d["MA"], rtol=1e-9)
    np.testing.assert_allclose(np.degrees(o["euler_angles"]), d["euler"], rtol=1e-12, atol=1e-12)
    assert math.degrees(o["beta"]) == pytest.approx(d["beta"], rel=1e-12)
    np.testing.assert_allclose([o["tension_A+"], o["tension_A-"]], np.asarray(d["Lambda"]) * 39.24, rtol=1e-9)
    assert o["line_length_A+"] == pytest.approx(d["LP"], rel=1e-14)


# --- the subset trim used for LAKSA's equilibrium finder ------------------------------------


def test_subset_trim_options(problem, model):
    u = model.control_vector({}, problem.p)
    # default residuals = the dy/dtau components of the free states (symmetric longitudinal
    # trim with varphi = eta = 0 kept from the guess): same root as the full trim (1e-12)
    r = lk.trim(model, problem.p, u, free_states=["gamma", "theta", "gamma_dot", "theta_dot"])
    np.testing.assert_allclose(r.y, ref("equilibrium")["u0_ctr0"], atol=1e-12)
    with pytest.raises(ValueError, match="square"):
        lk.trim(model, problem.p, u, free_states=["gamma", "theta"], residuals=["gamma_dot"])
    with pytest.raises(ValueError, match="neither a state"):
        lk.trim(model, problem.p, u, free_states=["gamma"], residuals=["no_such_output"])
    with pytest.raises(ValueError, match="components"):
        lk.trim(model, problem.p, u, free_states=["gamma"], residuals=["momentum"])
    with pytest.raises(ValueError, match="outside"):
        lk.trim(model, problem.p, u, free_states=["gamma"], residuals=["momentum[4]"])


def test_problem_file_rejects_a_bad_laksa_solve_table(tmp_path):
    src = data_dir("problems") / "kite_acrobat" / "example.toml"
    text = src.read_text().replace('"momentum[3]"', '"momentum[9]"')
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(lk.ProblemError, match="laksa_solve"):
        lk.load_problem(bad)
