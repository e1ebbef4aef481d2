"""KiteElastic against LAKSA's reference runs (GNU Octave run of the original code).

Reference files: ``tests/data/kite_elastic/`` (thinned copies of the LAKSA reference set).
State order and scaling are LAKSA's, so every number compares directly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.optimize as so

import laksa_ocp as lk
from laksa_ocp.dynamics.kite_elastic import dimensionless_groups, kite_elastic, mass_weights
from laksa_ocp.dynamics.kite_elastic_config import laksa_train
from laksa_ocp.dynamics.kite_elastic_modes import natural_modes
from laksa_ocp.inputs.kite_elastic import read_configuration
from laksa_ocp.registry import build_model
from laksa_ocp.resources import model_file
from laksa_ocp.simulate import SimulationOptions, simulate
from laksa_ocp.system import System
from tests.conftest import complex_array, load_reference

CASE = "Example_KE"


def ref(file: str) -> dict:
    return load_reference("kite_elastic", CASE, file)


@pytest.fixture(scope="module")
def train10() -> lk.Problem:
    return lk.load_problem("kite_elastic/train_10")


@pytest.fixture(scope="module")
def eq10(train10) -> lk.Equilibrium:
    return train10.equilibrium()


def match_eigenvalues(lam: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """``|lam - ref| / |ref|`` per reference eigenvalue, greedy nearest matching."""
    lam = np.asarray(lam, complex)
    used: set[int] = set()
    out = []
    for r in reference:
        d = np.abs(lam - r)
        d[list(used)] = np.inf
        k = int(np.argmin(d))
        used.add(k)
        out.append(d[k] / abs(r))
    return np.array(out)


# --- configuration and parameters ---------------------------------------------------------


def test_train_10_file_is_laksas_train():
    """The bundled file and the generated LAKSA train are the same configuration."""
    a = read_configuration(model_file("kite_elastic", "train_10"))
    b = laksa_train(10)
    assert a.topology == b.topology
    assert a.topology.n_states == 480
    assert dict(a.values) == pytest.approx(dict(b.values), rel=1e-15, abs=0)


def test_parameter_file_gives_laksa_dimensionless_groups(train10):
    """The SI file reproduces LAKSA's Fun_PND_KE numbers (relative 1e-13: LAKSA's PD values
    are in the file to 17 digits; only the order of the floating-point operations differs)."""
    import casadi as ca

    m = train10.model
    from laksa_ocp.dynamics.kite_elastic import topology_of

    topo = topology_of(m)
    pd = {s.name: float(v) for s, v in zip(m.parameters, train10.p, strict=True)}
    d = dimensionless_groups({k: ca.DM(v) for k, v in pd.items()}, topo)
    pnd = ref("params")["PND"]
    for k in range(10):
        kd = d["kites"][k]
        assert float(kd["mu"]) == pytest.approx(pnd["Kite"]["mu"][k], rel=1e-13)
        assert float(kd["sigma"]) == pytest.approx(pnd["Kite"]["Sigma"][k], rel=1e-13)
        assert float(kd["vt"]) == pytest.approx(pnd["Aero"]["vt"][k], rel=1e-13)
        iota = np.asarray(pnd["Kite"]["iota"])  # (3, 3, n_kites)
        assert float(kd["ixx"]) == pytest.approx(iota[0, 0, k], rel=1e-13)
        assert float(kd["izz"]) == pytest.approx(iota[2, 2, k], rel=1e-13)
    for j in range(20):
        td = d["tethers"][j]
        assert float(td["nu"]) == pytest.approx(pnd["Tether"]["nu"], rel=1e-13)
        assert float(td["ft"]) == pytest.approx(pnd["Tether"]["ft"], rel=1e-13)
        assert float(td["seda0"]) == pytest.approx(pnd["Tether"]["seda0"][j], rel=1e-13)
        assert [float(s) for s in td["sigma"]] == pytest.approx(pnd["Mass"]["Sigma"][j], rel=1e-13)
        assert [float(x) for x in td["xi"]] == pytest.approx(pnd["Mass"]["Xi"][j], rel=1e-13)


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4, 7])
def test_mass_weights_sum_to_one(n):
    w = mass_weights(n)
    assert len(w) == n
    assert sum(w) == pytest.approx(1.0 if n else 0.0, abs=1e-15)


# --- right-hand side ------------------------------------------------------------------------


@pytest.mark.parametrize("case", range(3))
def test_rhs_matches_laksa_10_kites(train10, case):
    """Fun_ODE_KE at three states near the equilibrium. Tolerance 1e-9 relative in the
    2-norm (observed ~1e-14: the formulas are the same, only the operation order differs)."""
    c = ref("rhs_checks")["cases"][case]
    f = train10.rhs(c["t"], np.asarray(c["y"]))
    r = np.asarray(c["dydt"])
    assert np.linalg.norm(f - r) / np.linalg.norm(r) < 1e-9


def laksa_controls_to_model(model: lk.Model, cfg, xc: list[float]) -> np.ndarray:
    """LAKSA's control vector (deflections, then seda, seda_dot per tether) in model order."""
    nk, topo = cfg.topology.n_kites, cfg.topology
    vals = dict(cfg.values)
    u = np.zeros(model.n_controls)
    u[: 3 * nk] = xc[: 3 * nk]
    for j, t in enumerate(topo.tethers):
        seda, seda_dot = xc[3 * nk + 2 * j], xc[3 * nk + 2 * j + 1]
        seda0 = (t.masses + 1) * vals["reference.length"] / vals[f"tether_{j + 1}.natural_length"]
        lam = seda0 / seda
        u[3 * nk + 2 * j] = lam
        u[3 * nk + 2 * j + 1] = -seda_dot * lam**2 / seda0  # exact derivative convention
    return u


def test_rhs_matches_laksa_irregular_3_kites():
    """LAKSA's pointwise case: 3 kites, 6 tethers with 3/2/1/0/4/3 masses, unequal lengths,
    off-centre attachment, deflections, control derivatives, sheared gusty wind, tau = 0.7.
    Tolerance 1e-9 relative in the 2-norm (observed ~1e-14)."""
    data = load_reference("kite_elastic", "pointwise", "kiteelastic_pointwise")["kiteelastic_pointwise"]
    path = model_file("kite_elastic", "irregular_3")
    cfg = read_configuration(path)
    m = build_model("kite_elastic", configuration=str(path), wind="shear_gust")
    u = laksa_controls_to_model(m, cfg, data["control_xc_laksa_order"])
    f = m.rhs(data["tau"], np.asarray(data["state_X"]), u, cfg.parameter_set().vector())
    r = np.asarray(data["rhs_DF"])
    assert np.linalg.norm(f - r) / np.linalg.norm(r) < 1e-9
    # the gusty, sheared wind and the CY quirk matter at this point: without them it differs
    plain = build_model("kite_elastic", configuration=str(path))
    f_plain = plain.rhs(data["tau"], np.asarray(data["state_X"]), u, cfg.parameter_set().vector())
    assert np.linalg.norm(f_plain - r) / np.linalg.norm(r) > 1e-6


# --- equilibrium ---------------------------------------------------------------------------


def test_equilibrium_matches_laksa(eq10):
    """LAKSA's Equilibrium_KE (Newton on its 210 unknowns, |F| = 4.6e-9): the same root.
    Tolerance 1e-8 on every state (observed ~3e-15)."""
    u0 = np.asarray(ref("equilibrium")["u0"])
    assert np.max(np.abs(eq10.y - u0)) < 1e-8
    # residual at the round-off floor of the stiff mass equations (LAKSA's own: 1.7e-9)
    assert eq10.residual < 1e-8


def test_equilibrium_outputs_match_laksa(train10, eq10):
    """Post-processed outputs at the equilibrium vs LAKSA's Fun_ODE_Full_Output_KE (body
    axes, dimensionless). Tolerance 1e-8 relative to each array's largest entry (both sides
    evaluate the same formulas at states equal to ~3e-15)."""
    full = ref("equilibrium")["full_nd"]
    m = train10.model
    out = m.evaluate_outputs(0.0, eq10.y, eq10.controls, train10.p, si=False)
    pairs = {
        "FA": "aero_force",
        "MA": "aero_moment",
        "F_Tether": "tether_force",
        "M_Tether": "tether_moment",
        "T_U": "force_from_below",
        "T_D": "force_from_above",
    }
    for key, name in pairs.items():
        r = np.asarray(full[key])  # (3, n_kites)
        ours = np.column_stack([out[f"kite{k + 1}_{name}"] for k in range(10)])
        assert np.max(np.abs(ours - r)) <= 1e-8 * max(1.0, np.max(np.abs(r))), key
    alpha = np.array([out[f"kite{k + 1}_alpha"] for k in range(10)])
    assert np.max(np.abs(alpha - np.asarray(full["alfa"]))) < 1e-10
    # LAKSA's example prints |T_U|/2 in N for every kite (spec table: 489.782203 N for kite 1)
    si = m.evaluate_outputs(0.0, eq10.y, eq10.controls, train10.p)
    T_U = np.asarray(ref("equilibrium")["post_dim"]["T_U"])
    assert si["kite1_tension"] == pytest.approx(np.linalg.norm(T_U[:, 0]) / 2, rel=1e-9)


def test_jacobian_rows_match_laksa(eq10):
    """AD Jacobian vs LAKSA's central differences (dh = 1e-6) on the 12 rows of kite 1.
    Tolerance 1e-6 of the largest entry: the differences carry O(dh^2) truncation and
    O(eps/dh) round-off (observed ~1e-9)."""
    Jr = np.asarray(ref("jacobian")["J_rows_kite1"])
    assert np.max(np.abs(eq10.jacobian[:12] - Jr)) <= 1e-6 * np.max(np.abs(Jr))


def test_eigenvalues_match_laksa(train10, eq10):
    """All 480 eigenvalues of LAKSA's finite-difference Jacobian, relative 1e-5 (observed:
    worst 6e-7 on the slow lateral modes, which the finite differences resolve least well;
    median 1e-9)."""
    lam_ref = complex_array(ref("jacobian")["eig"]["eigenvalues"])
    rel = match_eigenvalues(eq10.eigenvalues, lam_ref)
    assert rel.max() < 1e-5
    assert eq10.eigenvalues.real.max() == pytest.approx(4.9604004462e-02, rel=1e-5)
    assert eq10.eigenvalues.real.min() == pytest.approx(-4.341654e4, rel=1e-6)


def test_natural_modes_split_and_label(train10, eq10):
    """Mirror symmetry splits the Jacobian into two 240 blocks (coupling at round-off), with
    the same eigenvalues as the full problem; the unstable mode is lateral, the slowest
    longitudinal one is LAKSA's -0.117925, and it moves the upper part of the train most."""
    nm = natural_modes(train10.model, eq10.jacobian, train10.p)
    assert nm.split_error < 1e-12
    assert nm.symmetry.count("longitudinal") == 240
    rel = match_eigenvalues(nm.eigenvalues, eq10.eigenvalues)
    assert rel.max() < 1e-6
    assert nm.symmetry[0] == "lateral" and nm.eigenvalues[0].real > 0
    k = nm.symmetry.index("longitudinal")
    assert nm.eigenvalues[k].real == pytest.approx(-0.1179246369, rel=1e-6)
    assert np.allclose(nm.participation.sum(axis=0), 1.0)
    moved = [b for b, _ in nm.dominant_bodies(k)]
    assert moved[0] in ("tether19", "tether20")
    # eigenvector property A v = lambda v holds for the mapped-back vectors
    v = nm.vectors[:, 0]
    assert np.linalg.norm(eq10.jacobian @ v - nm.eigenvalues[0] * v) < 1e-8 * np.linalg.norm(eq10.jacobian)


# --- massless tethers, rigid limit -------------------------------------------------------


def test_massless_train_pitch_matches_rigid_tether_train():
    """Spec cross-model hook: with massless, drag-free tethers (no lumped masses) the
    10-kite trim pitch angles equal the rigid-tether train's (LAKSA KiteTrain), given to
    6 decimals in degrees: tolerance 2e-6 deg (rounding plus the O(1/EA) stretch)."""
    cfg = laksa_train(10, masses=0)
    m = kite_elastic(configuration_object=cfg)
    p = cfg.parameter_set().vector()
    eq = lk.equilibrium(m, p, m.control_vector(None, p))
    theta = np.degrees([eq.y[12 * k + 7] for k in range(10)])
    expected = [
        6.788030,
        6.789806,
        6.792823,
        6.798140,
        6.807924,
        6.826853,
        6.865745,
        6.951807,
        7.161382,
        7.745614,
    ]
    assert np.max(np.abs(theta - expected)) < 2e-6


def rigid_single_kite_trim(m: lk.Model, p: np.ndarray, length: float, g: np.ndarray) -> np.ndarray:
    """Symmetric equilibrium of one kite held by two rigid, massless tethers of dimensionless
    ``length`` from the anchor to its points ``(gx, +-gy, gz)`` (body axes, dimensionless):
    unknowns x, z, theta and the tension; equations the x and z forces, the pitch moment and
    the length constraint. Aerodynamics from the KiteElastic model's outputs."""
    u = m.control_vector(None, p)

    def residual(z):
        x, zz, th, T = z
        y = np.zeros(m.n_states)
        y[0], y[2], y[7] = x, zz, th
        o = m.evaluate_outputs(0.0, y, u, p, si=False)
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])
        f = o["kite1_aero_force"] + R @ np.array([0.0, 0.0, 1.0])
        mom = o["kite1_aero_moment"].copy()
        cons = []
        for side in (1.0, -1.0):
            gi = g * np.array([1.0, side, 1.0])
            rA = np.array([x, 0.0, zz]) + R.T @ gi
            FB = -T * (R @ (rA / np.linalg.norm(rA)))
            f, mom = f + FB, mom + np.cross(gi, FB)
            cons.append(np.linalg.norm(rA) - length)
        return [f[0], f[2], mom[1], cons[0]]

    sol = so.fsolve(residual, [-0.5, -0.85, 0.15, 5.0], xtol=1e-14)
    assert np.max(np.abs(residual(sol))) < 1e-12
    return sol


def test_one_kite_stiff_limit_approaches_rigid_tether_trim():
    """One kite on two massless, drag-free tethers: as EA grows the elastic equilibrium
    tends to the rigid-tether equilibrium with an error proportional to 1/EA (the stretch
    T L/(EA)). Observed: the position error falls by 10.000 per decade of E (first order);
    the pitch is the same for every E (a top kite's trim depends on alpha alone)."""
    cfg = laksa_train(1, masses=0)
    m = kite_elastic(configuration_object=cfg)
    base = cfg.parameter_set()
    rigid = rigid_single_kite_trim(m, base.vector(), 1.0, np.array([0.75, 2.9, 2.0]) / 100)
    errors = []
    for E in (9e10, 9e11, 9e12):
        p = base.replace({"tether_1.young_modulus": E, "tether_2.young_modulus": E}).vector()
        eq = lk.equilibrium(m, p, m.control_vector(None, p))
        errors.append(np.hypot(eq.y[0] - rigid[0], eq.y[2] - rigid[1]))
        assert eq.y[7] == pytest.approx(rigid[2], abs=1e-12)
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all(np.abs(ratios - 10.0) < 0.01)
    assert errors[-1] < 2e-6


# --- simulation ---------------------------------------------------------------------------


def test_example_simulation_cvodes_sparse(train10, eq10):
    """Example_KE's run (equilibrium + LAKSA's fixed perturbation, tau = 0..20): CVODES BDF
    with a sparse LU completes (LAKSA's Octave ode15s stalled at t = 6e-8), the fast tether
    modes die out and the train stays near the equilibrium except for the slowly growing
    lateral mode; halving the tolerance changes the final state by less than 1e-4."""
    x0 = train10.initial_state()
    runs = []
    for rtol in (1e-6, 1e-8):
        tr = train10.simulate(options=SimulationOptions(rtol=rtol, atol=rtol * 1e-3))
        assert tr.completed, tr.message
        runs.append(tr.y[-1])
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-4
    dev = runs[1] - eq10.y
    assert np.max(np.abs(dev)) < 0.05
    assert np.max(np.abs(x0 - eq10.y)) < 1.1e-3


def test_small_perturbation_follows_linearisation():
    """A 1e-7 perturbation of the 2-kite train, flown 2 tau, matches exp(A tau) applied to
    it within 1e-3 of its size: the integrator, the AD Jacobian and the equilibrium agree
    (nonlinear terms are O(1e-7) relative; integrator error ~1e-10 absolute)."""
    prob = lk.load_problem("kite_elastic/train_2")
    eq = prob.equilibrium()
    n = prob.model.n_states
    d0 = 1e-7 * np.mod(np.arange(1, n + 1) * 0.6180339887498949, 1.0)
    tau = np.linspace(0.0, 2.0, 5)
    tr = simulate(prob.system, prob.p, eq.y + d0, tau, SimulationOptions(rtol=1e-11, atol=1e-14))
    assert tr.completed
    for k, t in enumerate(tau[1:], start=1):
        lin = sla.expm(eq.jacobian * t) @ d0
        assert np.linalg.norm(tr.y[k] - eq.y - lin) < 1e-3 * np.linalg.norm(lin)


def test_energy_conserved_without_aero_and_damping():
    """Two kites on four tethers (3 masses each), air density 0 (no aerodynamics, no drag)
    and zero damping time: kinetic + gravitational + elastic energy is conserved while the
    system falls and its segments go slack and taut again (the slack rule is conservative).
    Tolerance 1e-7 of the kinetic energy reached (observed ~2e-9 at rtol 1e-10)."""
    cfg = laksa_train(2)
    m = kite_elastic(configuration_object=cfg)
    base = cfg.parameter_set()
    p_eq = base.vector()
    y0 = lk.equilibrium(m, p_eq, m.control_vector(None, p_eq)).y.copy()
    rng = np.random.default_rng(3)
    for b in (0, 12):
        y0[b + 3 : b + 6] += 0.02 * rng.standard_normal(3)
        y0[b + 9 : b + 12] += 0.2 * rng.standard_normal(3)
    changes = {"environment.air_density": 0.0}
    changes.update({f"tether_{j}.damping_time": 0.0 for j in range(1, 5)})
    p = base.replace(changes).vector()
    tau = np.linspace(0.0, 1.0, 21)
    # no ground model: let the tether masses fall through z = 0 (uniform wind, no aero)
    opts = SimulationOptions(rtol=1e-10, atol=1e-12, stop_on_ground=False)
    tr = simulate(System(m), p, y0, tau, opts)
    assert tr.completed, tr.message
    u = m.control_vector(None, p)
    K, U = (
        np.array([float(m.energy(t, y, u, p)[i]) for t, y in zip(tr.tau, tr.y, strict=True)]) for i in (0, 1)
    )
    E = K + U
    strains = [tr[f"tether{j}_strains"] for j in range(1, 5)]
    assert min(s.min() for s in strains) < 0 < max(s.max() for s in strains)  # slack and taut
    assert np.max(np.abs(E - E[0])) < 1e-7 * K.max()


# --- configuration errors -----------------------------------------------------------------

TRAIN_2 = model_file("kite_elastic", "train_2").read_text()


@pytest.mark.parametrize(
    ("old", "new", "key", "words"),
    [
        (
            "down = 1\nup = 2\nnatural_length",
            "down = 1\nup = 5\nnatural_length",
            "tether[3].up",
            "does not exist",
        ),
        (
            "down = 1\nup = 2\nnatural_length",
            "down = 7\nup = 2\nnatural_length",
            "tether[3].down",
            "does not exist",
        ),
        ("down = 1\nup = 2\nnatural_length", "down = 2\nup = 2\nnatural_length", "tether[3].down", "itself"),
        (
            'value = 150.0, unit = "m" }\ndiameter',
            'value = -150.0, unit = "m" }\ndiameter',
            "tether[1].natural_length",
            "outside",
        ),
        ("masses = 5", "masses = -1", "tether[1].masses", "outside"),
        ("masses = 5", "masses = 2.5", "tether[1].masses", "integer"),
        (
            '[[tether]]\ndown = "ground"',
            '[[tether]]\ndown = "ground"\ndown_point = { value = [0.1, 0, 0], unit = "m" }',
            "tether[1].down_point",
            "anchor",
        ),
        ('mass = { value = 6.0, unit = "kg" }', 'mass = { value = 6.0, unit = "g" }', "kite[1].mass", "unit"),
        (
            'mass = { value = 6.0, unit = "kg" }',
            'mas = { value = 6.0, unit = "kg" }',
            "kite[1].mas",
            "unknown key",
        ),
    ],
)
def test_configuration_errors_name_file_and_key(tmp_path, old, new, key, words):
    assert old in TRAIN_2
    f = tmp_path / "bad.toml"
    f.write_text(TRAIN_2.replace(old, new, 1))
    with pytest.raises(lk.ParameterError) as err:
        read_configuration(f)
    assert err.value.key == key and err.value.file == str(f)
    assert words in str(err.value)


def test_disconnected_kite_is_rejected(tmp_path):
    """A third kite with no tether: named as not connected to the ground."""
    f = tmp_path / "lonely.toml"
    f.write_text(
        TRAIN_2.replace(
            '[[kite]]\nname = "upper kite"', '[[kite]]\nname = "upper kite"\n\n[[kite]]\nname = "lonely"'
        )
    )
    with pytest.raises(lk.ParameterError, match="not connected to the ground") as err:
        read_configuration(f)
    assert err.value.key == "kite[3]"


def test_problem_with_user_configuration(tmp_path):
    """A user's configuration next to a problem file fixes the model's structure."""
    (tmp_path / "mine.toml").write_text(TRAIN_2.replace("masses = 5", "masses = 4"))
    (tmp_path / "prob.toml").write_text(
        '[about]\ntitle = "t"\nsource = "s"\n[model]\nname = "kite_elastic"\nparameters = "mine.toml"\n'
    )
    prob = lk.load_problem(tmp_path / "prob.toml")
    assert prob.model.n_states == 12 * 2 + 6 * (4 + 4 + 2 + 2)
    assert prob.equilibrium().residual < 1e-8
