"""KiteFlex against LAKSA's reference runs (GNU Octave run of the original code).

Reference files: ``tests/data/kite_flex/<case>/`` (thinned copies of the LAKSA reference
set). State order and scaling are LAKSA's, so every number compares directly.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.dynamics.kite_flex import dimensionless_groups, kite_flex
from laksa_ocp.laws.laksa_kite_flex import (
    equilibrium_targets,
    kite_flex_equilibrium,
    system_jacobian,
)
from laksa_ocp.registry import build_model
from laksa_ocp.resources import model_file
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System
from tests.conftest import complex_array, load_reference

CASES = {
    "ground_gen": "Example_GroGen_KF",
    "fly_gen": "Example_FlyGen_KF",
    "steering": "Example_Steering_KF",
    "close_loop": "Example_Close_Loop_KF",
}


@pytest.fixture(scope="module")
def problems() -> dict[str, lk.Problem]:
    return {name: lk.load_problem(f"kite_flex/{name}") for name in CASES}


def ref(name: str, file: str) -> dict:
    return load_reference("kite_flex", CASES[name], file)


def open_loop(problem: lk.Problem) -> System:
    """The close-loop drone with LAKSA's open-loop control type 2 (targets, no PID)."""
    return System(problem.model, dataclasses.replace(problem.law, type=2))


def rhs_cases() -> list[tuple[str, str, int]]:
    out = []
    for name in CASES:
        keys = ("open_loop", "closed_loop") if name == "close_loop" else ("cases",)
        out += [(name, k, i) for k in keys for i in range(3)]
    return out


def match_eigenvalues(lam: np.ndarray, reference: np.ndarray) -> float:
    """Worst ``|lam - ref| / max(1, |ref|)`` over a greedy nearest matching."""
    lam = np.asarray(lam, complex)
    used: set[int] = set()
    worst = 0.0
    for r in reference:
        d = np.abs(lam - r)
        d[list(used)] = np.inf
        k = int(np.argmin(d))
        used.add(k)
        worst = max(worst, d[k] / max(1.0, abs(r)))
    return worst


# --- parameters ------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CASES))
def test_parameter_sets_give_laksa_dimensionless_groups(problems, name):
    """The SI parameter files reproduce LAKSA's Fun_PND_KF numbers.

    Tolerance 1e-13 relative: the files hold LAKSA's PD values to 17 digits (angles in
    degrees), so only round-off separates the two evaluations of the same formulas.
    """
    pr = problems[name]
    PND = ref(name, "params")["PND"]
    NG = pr.model.options["rotors"]
    d = dimensionless_groups(dict(zip(pr.model.parameter_names, pr.p, strict=True)), NG)
    pairs = [
        (d["mu"], PND["Kite"]["mu"]),
        (d["c"], PND["Kite"]["c"]),
        (d["b"], PND["Kite"]["b"]),
        (d["vw"], PND["Env"]["vw"]),
        (d["Omega_w"], PND["Env"]["Omega"]),
        (d["vt"], PND["Aero"]["vt"]),
        (d["lb0"], PND["Bridle"]["lb"]),
        (d["delta0"], PND["Bridle"]["delta"]),
        (d["sigma"], PND["Tether"]["Sigma"]),
        (d["Xi"], PND["Tether"]["Xi"]),
        (d["Cmdelta_e"], PND["Aero"]["Cmdelta_e"]),
        (d["Cydelta_r"], PND["Aero"]["Cydelta_r"]),
        (d["Cldelta_r"], PND["Aero"]["Cldelta_r"]),
        (d["Cndelta_r"], PND["Aero"]["Cndelta_r"]),
        (d["Cldelta_a"], PND["Aero"]["Cldelta_a"]),
    ]
    if NG:
        pairs += [(d["sigmaG"], PND["Gen"]["Sigma"]), (d["lG"], PND["Gen"]["l"]), (d["chi"], PND["Gen_Chi"])]
    for ours, theirs in pairs:
        assert float(ours) == pytest.approx(theirs, rel=1e-13, abs=1e-300)
    np.testing.assert_allclose(np.asarray(d["iK"]), np.asarray(PND["Kite"]["ik"]), rtol=1e-13, atol=0)


# --- right-hand sides -----------------------------------------------------------------


@pytest.mark.parametrize(("name", "key", "index"), rhs_cases())
def test_rhs_matches_laksa(problems, name, key, index):
    """dy/dtau at LAKSA's non-equilibrium reference states, with each example's law.

    Tolerance 1e-9 relative (norm-wise), the brief's figure. Measured: <= 1e-13. LAKSA
    solves the mass-matrix system with LU (cond(M) up to 4.5e8 with rotors); we solve it
    with a Jacobi-scaled symbolic Cholesky after eliminating the rotor rows, which agrees
    with an iteratively refined solve to 1e-14 (CasADi's generic symbolic solve loses
    up to 3.6e-9 on the fly-gen matrices, hence the custom solve).
    """
    pr = problems[name]
    c = ref(name, "rhs_checks")[key][index]
    if key == "open_loop":
        f = open_loop(pr).evaluate_rhs(c["t"], np.asarray(c["y"]), pr.p)
    else:
        f = pr.rhs(c["t"], c["y"])
    want = np.asarray(c["dydt"])
    assert np.linalg.norm(f - want) / np.linalg.norm(want) < 1e-9


@pytest.mark.parametrize(("name", "key", "index"), rhs_cases())
def test_post_processing_matches_laksa(problems, name, key, index):
    """alpha, beta, kite position and the tether load path (LAKSA Fun_Post_KF, dimensionless).

    Tolerance 1e-9 relative to the largest joint force: the load path uses the
    accelerations (same conditioning argument as the RHS). Also the Newton-Euler
    consistency of the kite (our analogue of LAKSA's Error_C, which is ~1e-15 there).
    """
    pr = problems[name]
    c = ref(name, "rhs_checks")[key][index]
    system = open_loop(pr) if key == "open_loop" else pr.system
    x = np.asarray(c["y"])
    outs = system.outputs(c["t"], x, pr.p)
    o = dict(zip(pr.model.output_names, (np.asarray(v).ravel() for v in outs), strict=True))
    post = c["post_nd"]
    assert o["alpha"][0] == pytest.approx(post["alfa_K"], rel=1e-12, abs=1e-14)
    assert o["beta"][0] == pytest.approx(post["beta_K"], rel=1e-12, abs=1e-14)
    np.testing.assert_allclose(o["position_kite"], post["rK"], rtol=1e-12, atol=1e-14)
    tension = np.asarray(post["Tension"])  # 3 x (N+1), columns ground -> kite
    ours = o["tether_forces"].reshape(-1, 3).T
    assert np.max(np.abs(ours - tension)) <= 1e-9 * np.max(np.abs(tension))
    assert o["newton_euler_error"][0] < 1e-10


# --- equilibria and stability ---------------------------------------------------------


@pytest.mark.parametrize("name", ["ground_gen", "fly_gen", "close_loop"])
def test_equilibrium_matches_laksa(problems, name):
    """LAKSA's equilibrium procedure (subset Newton), state and controls within 1e-8.

    1e-8 is the brief's figure; LAKSA stops its finite-difference Newton at
    |RHS|_2 < 5e-11, so its state carries ~1e-13 of error (measured agreement <= 1.1e-13).
    """
    pr = problems[name]
    want = ref(name, "equilibrium")
    eq = kite_flex_equilibrium(pr)
    np.testing.assert_allclose(eq.y, want["u0"][: pr.model.n_states], rtol=0, atol=1e-8)
    # the problem file's [expected] table holds the same LAKSA numbers
    nq = pr.model.n_coordinates
    np.testing.assert_allclose(
        eq.y[:nq], pr.expected["equilibrium_state"], rtol=0, atol=pr.expected["equilibrium_tolerance"]
    )
    if name != "ground_gen":
        targets = equilibrium_targets(pr.model, pr.p, eq)
        xi = targets["motor_torque"] / pr.model.si_factor("moment", pr.p)
        assert xi == pytest.approx(want["xi_Rotor_Eq"], rel=1e-8)
        assert targets["aileron"] == pytest.approx(want["delta_a_Eq"], rel=1e-8)
        # the problem file carries the same targets (LAKSA copies them into PND.Target)
        assert pr.law.motor_torque == pytest.approx(targets["motor_torque"], rel=1e-8)
        assert pr.law.aileron == pytest.approx(targets["aileron"], rel=1e-8)
        assert pr.expected["aileron"] == pytest.approx(targets["aileron"], rel=1e-8)
    # SI post-processing at the equilibrium (LAKSA Fun_Post_KF, Flag_Dim = 1), 1e-9 rel.
    post = want.get("post_dim") or want["post_dim_open_loop"]
    T = np.linalg.norm(np.asarray(post["Tension"]), axis=0)
    np.testing.assert_allclose(eq.outputs["tensions"], T, rtol=1e-9)
    np.testing.assert_allclose(eq.outputs["position_kite"], post["rK"], rtol=1e-9, atol=1e-9)
    assert math.degrees(eq.outputs["alpha"]) == pytest.approx(post["alfa_K"], rel=1e-9)
    np.testing.assert_allclose(eq.outputs["aero_force_body"], post["FA_K"], rtol=1e-9, atol=1e-9)


def test_ground_gen_problem_equilibrium_full_newton(problems):
    """Problem.equilibrium() (full-state exact Newton from the model's guess) finds the same
    root for ground generation (its Jacobian is regular); 1e-8 as above."""
    pr = problems["ground_gen"]
    eq = pr.equilibrium()
    np.testing.assert_allclose(eq.y, ref("ground_gen", "equilibrium")["u0"], rtol=0, atol=1e-8)
    assert eq.stable


def test_fly_gen_equilibrium_identities(problems):
    """Spec 18.7 and 11: xi_eq = l_G chi C_m v_w^2 cos^2(theta) (machine precision, 1e-12
    relative) and the generated power 4 x 2.397740872 N m x 366.5191429 rad/s = 3515.27 W."""
    pr = problems["fly_gen"]
    eq = kite_flex_equilibrium(pr)
    d = dimensionless_groups(dict(zip(pr.model.parameter_names, pr.p, strict=True)), 4)
    theta = eq.y[2 * 3]
    xi = eq.controls[pr.model.control_index("motor_torque_1")]
    assert xi == pytest.approx(
        float(d["lG"] * d["chi"] * d["Cm"] * d["vw"] ** 2) * math.cos(theta) ** 2, rel=1e-12
    )
    assert eq.outputs["rotor_power"] == pytest.approx(4 * 2.397740872 * 366.5191429, rel=1e-9)
    assert not eq.stable


@pytest.mark.parametrize("name", ["ground_gen", "fly_gen"])
def test_eigenvalues_match_laksa(problems, name):
    """Eigenvalues of the exact AD Jacobian vs LAKSA's central-difference Jacobian (step
    1e-8): 1e-5 relative (|d lambda| / max(1, |lambda|)). Measured <= 9e-7: the
    difference is LAKSA's finite-difference error."""
    pr = problems[name]
    eq = kite_flex_equilibrium(pr)
    want = complex_array(ref(name, "jacobian")["eig"]["eigenvalues"])
    assert match_eigenvalues(eq.eigenvalues, want) < 1e-5


@pytest.mark.parametrize("loop", ["open_loop", "closed_loop"])
def test_close_loop_eigenvalues_match_laksa(problems, loop):
    """Open loop (type 2, 20 states, unstable) and PID closed loop (type 5, 23 states,
    stable) at the equilibrium; 1e-5 relative as above (measured <= 3e-7)."""
    pr = problems["close_loop"]
    want = ref("close_loop", "jacobian")[loop]
    system = open_loop(pr) if loop == "open_loop" else pr.system
    lam = np.linalg.eigvals(system_jacobian(system, 0.0, np.asarray(want["x"]), pr.p))
    ref_lam = complex_array(want["eig"]["eigenvalues"])
    assert match_eigenvalues(lam, ref_lam) < 1e-5
    assert (np.max(lam.real) > 0.4) == (loop == "open_loop")


# --- trajectories ---------------------------------------------------------------------


@pytest.mark.parametrize("name", list(CASES))
def test_trajectory_matches_laksa(problems, name):
    """Trajectories vs LAKSA's ode45 runs with DEFAULT tolerances (RelTol 1e-3, AbsTol 1e-6).

    Ours are integrated at rtol 1e-10 (1e-8 for the closed loop), so the difference is the
    reference's own error. A coarse ode45 run controls the local error at ~1e-3 of each
    component, and the global error grows along unstable directions (the fly-gen and
    open-loop drone equilibria are unstable), so we allow 2e-3 of each state's largest
    magnitude over the run (+1e-6). Measured: 1.3e-4 (ground-gen), 8e-4 (fly-gen), 7e-4
    (closed loop). The steering orbit passes within 2 deg of theta = -90 deg, where yaw and
    roll rates swing to ~66; there the coarse run drifts in phase, and we allow 1e-2
    (measured 4.9e-3); :func:`test_steering_orbit_matches_tight_laksa_run` checks it tightly.
    """
    pr = problems[name]
    tr = ref(name, "trajectory")
    t = np.asarray(tr["t"])
    Y = np.asarray(tr["state"])
    np.testing.assert_array_equal(Y[0], pr.initial_state())
    traj = pr.simulate(end=float(t[-1]))
    assert traj.completed, traj.message
    idx = np.rint(t / pr.tau_step).astype(int)
    np.testing.assert_allclose(traj.tau[idx], t, atol=1e-12)
    scale = np.max(np.abs(Y), axis=0)
    rel = 1e-2 if name == "steering" else 2e-3
    assert np.all(np.abs(traj.y[idx] - Y) <= rel * scale + 1e-6)
    # tension magnitudes (SI) along the run, same tolerance relative to the largest
    T = np.asarray(tr["post_dim"]["Tension"]).reshape(len(t), 3, -1, order="F")
    Tm = np.linalg.norm(T, axis=1)
    assert np.max(np.abs(traj["tensions"][idx] - Tm)) <= rel * np.max(Tm)


def test_steering_orbit_matches_tight_laksa_run(problems):
    """Spec 18.4: LAKSA in Octave, ode45 at RelTol = AbsTol = 1e-8 (805 s): y(T_p) and
    y(1.2), and the periodicity error 1.1654e-4. Tolerance 1e-6 absolute: ~100x the
    expected error of a 1e-8 run (ours agrees with the spec's converged 1e-12 prototype
    to 1.1e-9, which itself agrees with this LAKSA run to 2e-9)."""
    pr = problems["steering"]
    traj = pr.simulate()
    y_tp = [0.469235431122, -0.227394150079, -0.149380328202, 0.992557050373, 1.18090578888,
            -0.094330575744, -0.361418180146, -3.05607753251, 1.29867700792, 1.33456233985]  # fmt: skip
    y_12 = [0.121216308342, -0.0445476115921, 0.269113480192, -1.19167523744, 5.06695749355,
            0.119414936655, 0.422792668304, 2.24583011796, 1.11664260356, 1.20600326879]  # fmt: skip
    np.testing.assert_allclose(traj.y[-1], y_tp, rtol=0, atol=1e-6)
    np.testing.assert_allclose(traj.y[int(round(1.2 / pr.tau_step))], y_12, rtol=0, atol=1e-6)
    assert np.max(np.abs(traj.y[-1] - traj.y[0])) == pytest.approx(1.1654e-4, rel=1e-3)
    assert np.min(traj.y[:, 2]) < math.radians(-88)  # passes near gimbal lock


def test_reel_out_trajectory_matches_laksa(problems):
    """Spec 18.6: from the ground-gen equilibrium, control type 4 (l_t = (1 + 0.1 tau)/3)
    for 1 tau; LAKSA ode45 at RelTol = AbsTol = 1e-10. Exercises every rheonomic term
    (variable rod mass, dl_t/dtau). Tolerance 1e-9 absolute (measured 2.8e-11), tensions
    (N) 1e-8 relative (given to 12 digits)."""
    pr = problems["ground_gen"]
    eq = kite_flex_equilibrium(pr)
    system = System(pr.model, dataclasses.replace(pr.law, type=4, eps_lt=0.1))
    traj = simulate(system, pr.p, eq.y, np.linspace(0.0, 1.0, 11), SimulationOptions(rtol=1e-12, atol=1e-13))
    q = [0.707959097874176, 0.990065697216548, 1.18246289825572, 0, 0, 0, 0.0311963103548483, 0, 0]
    u = [-0.180214081656445, -0.149494010896099, -0.0781627254982738, 0, 0, 0, 0.0410738186176314, 0, 0]
    np.testing.assert_allclose(traj.y[-1], q + u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        traj["tensions"][-1], [33.2899239587, 35.3897691677, 38.1245378615, 41.1810876464], rtol=1e-8
    )
    # reel speed N dl_t/dt = 0.1 sqrt(g L0) and winch power |T_ground| x reel speed
    v = 0.1 * math.sqrt(9.81 * 300)
    np.testing.assert_allclose(traj["reel_speed"], v, rtol=1e-14)
    assert traj["winch_power"][-1] == pytest.approx(33.2899239587 * v, rel=1e-8)


# --- model properties -----------------------------------------------------------------


def test_implicit_form_consistent_with_ode(problems):
    """E(y) ydot = f(y) at a reference state of every case (1e-9 relative to |f|, the
    mass-matrix conditioning argument of the RHS test)."""
    for name, pr in problems.items():
        c = ref(name, "rhs_checks")["closed_loop" if name == "close_loop" else "cases"][0]
        n = pr.model.n_states
        y = np.asarray(c["y"])[:n]
        u = np.asarray(pr.system.controls(c["t"], np.asarray(c["y"]), pr.p)).ravel()
        E, f = (np.asarray(a) for a in pr.model.implicit(c["t"], y, u, pr.p))
        ydot = pr.model.rhs(c["t"], y, u, pr.p)
        assert np.linalg.norm(E @ ydot - f.ravel()) <= 1e-9 * np.linalg.norm(f)


def test_energy_conserved_without_forces_or_reeling(problems):
    """No air (rho = 0: no aero, drag or rotor loads), zero motor torque, fixed controls:
    LAKSA's Jacobi energy H is a constant of motion (spec 18.7). Fly-gen set (4 spinning
    rotors, gyroscopic coupling), 0.5 tau from a perturbed state. Tolerance 1e-9 relative
    to |T| + |U| for an integration at rtol 1e-12."""
    pr = problems["fly_gen"]
    p = pr.parameters.replace({"environment.air_density": 0.0}).vector()
    law = dataclasses.replace(pr.law, motor_torque=0.0, aileron=0.0)
    y0 = np.asarray(pr.initial_state()) + 0.01
    traj = simulate(
        System(pr.model, law), p, y0, np.linspace(0, 0.5, 6), SimulationOptions(rtol=1e-12, atol=1e-12)
    )
    assert traj.completed
    H = traj["jacobi_energy"]
    size = abs(traj["kinetic_energy"][0]) + abs(traj["potential_energy"][0])
    assert np.max(np.abs(H - H[0])) <= 1e-9 * size
    assert np.ptp(traj["kinetic_energy"]) > 1e-3 * size  # energy is exchanged, not trivially constant


def test_jacobi_energy_balance_with_reeling(problems):
    """No air, the tether reeled sinusoidally (control type 1): LAKSA's Jacobi energy
    is no longer constant; its rate is minus the explicit time derivative of the
    Lagrangian, dH/dtau = -(dL/dc c' + dL/dc' c''), spec 4.3. Here that derivative is
    taken by AD from the model's energies with respect to the control levels, and its
    integral along a CVODES run (Simpson on a 1e-3 grid, rtol 1e-12) must match the
    change of H to 1e-9 of |T| + |U|."""
    import casadi as ca

    pr = problems["ground_gen"]
    m = pr.model
    p = pr.parameters.replace({"environment.air_density": 0.0}).vector()
    law = dataclasses.replace(pr.law, type=1, eps_lt=0.05, ome_lt=3.0)
    system = System(m, law)
    y0 = np.asarray(pr.initial_state()[: m.n_states]) + 0.005
    tau = np.linspace(0.0, 0.5, 501)
    traj = simulate(system, p, y0, tau, SimulationOptions(rtol=1e-12, atol=1e-12))
    assert traj.completed
    t, y, u = ca.SX.sym("t"), ca.SX.sym("y", m.n_states), ca.SX.sym("u", m.n_controls)
    T_kin, U_pot = m.energy(t, y, u, p)
    dL_du = ca.Function("dL_du", [t, y, u], [ca.gradient(T_kin - U_pot, u)])
    # rate of each control level: the next level of its chain (the top level is absent
    # from L, which the assertion below checks)
    rate_of = {c.derivative_of: i for i, c in enumerate(m.controls) if c.derivative_of}
    rates = []
    for tk, yk in zip(traj.tau, traj.y, strict=True):
        uk = np.asarray(system.controls(tk, yk, p)).ravel()
        g = np.asarray(dL_du(tk, yk[: m.n_states], uk)).ravel()
        udot = np.array([uk[rate_of[c.name]] if c.name in rate_of else 0.0 for c in m.controls])
        tops = [i for i, c in enumerate(m.controls) if c.name not in rate_of and c.derivative_of]
        assert np.all(g[tops] == 0.0)
        rates.append(-float(g @ udot))
    rates = np.asarray(rates)
    h = tau[1] - tau[0]
    simpson = h / 3 * (rates[0:-1:2] + 4 * rates[1::2] + rates[2::2])
    predicted = np.concatenate([[0.0], np.cumsum(simpson)]) * m.si_factor("energy", p)
    H = traj["jacobi_energy"][::2]  # SI
    size = abs(traj["kinetic_energy"][0]) + abs(traj["potential_energy"][0])
    assert np.ptp(H) > 1e-3 * size  # reeling really changes H
    assert np.max(np.abs(H - H[0] - predicted)) <= 1e-9 * size


def test_mirror_symmetry_ground_gen(problems):
    """Left-right mirror (varphi, psi, phi, eta and rates -> -) maps the vector field onto
    itself for N_G = 0 (spec 18.7); 1e-12 relative."""
    pr = problems["ground_gen"]
    m = pr.model
    c = ref("ground_gen", "rhs_checks")["cases"][0]
    y = np.asarray(c["y"])
    flip = np.ones(m.n_states)
    for k, n in enumerate(m.state_names):
        if n.startswith(("varphi", "psi", "phi")):
            flip[k] = -1.0
    u = m.control_vector({"bridle_azimuth": 0.05, "bridle_azimuth_rate": 0.01}, pr.p)
    u_m = m.control_vector({"bridle_azimuth": -0.05, "bridle_azimuth_rate": -0.01}, pr.p)
    f = m.rhs(0.0, y, u, pr.p)
    f_m = m.rhs(0.0, flip * y, u_m, pr.p)
    np.testing.assert_allclose(f_m, flip * f, rtol=1e-12, atol=1e-12 * np.max(np.abs(f)))


def test_default_problem_and_build_options():
    """load_problem("kite_flex") reads models/kite_flex/default.toml (ground-gen set)."""
    pr = lk.load_problem("kite_flex")
    assert pr.model.n_states == 18
    assert np.all(np.isfinite(pr.rhs(0.0, pr.model.trim_guess)))
    with pytest.raises(ValueError):
        kite_flex(n_rods=0)
    assert build_model("kite_flex", n_rods=1).n_states == 10


@pytest.mark.parametrize("n_rods", [1, 3, 10])
def test_builds_and_simulates_for_n_rods(n_rods):
    """The ground-gen kite with N rods: builds, and a straight-tether start near the N = 3
    equilibrium flies 0.05 tau with finite states and a positive ground tension."""
    t0 = time.perf_counter()
    model = build_model("kite_flex", n_rods=n_rods)
    build_s = time.perf_counter() - t0
    assert build_s < 60
    params = lk.load_parameters(model_file("kite_flex", "ground_gen"), model.parameters)
    y0 = np.zeros(model.n_states)
    y0[:n_rods] = np.linspace(1.03, 1.17, n_rods)
    y0[2 * n_rods] = 0.108
    traj = simulate(System(model), params.vector(), y0, np.linspace(0, 0.05, 6), SimulationOptions(rtol=1e-8))
    assert traj.completed
    assert np.all(traj["tension_ground"] > 0)


@pytest.mark.slow
def test_builds_and_simulates_for_20_rods():
    """As above for N = 20 (an 86-state model)."""
    test_builds_and_simulates_for_n_rods(20)
