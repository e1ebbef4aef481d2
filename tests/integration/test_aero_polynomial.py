"""KiteFlex with the polynomial aerodynamic model (``aero = "polynomial"``) and the AP2 data.

Checks: exact reduction to LAKSA's constant-derivative model; the coefficient polynomials
against a hand transcription of the AP2 table (awebox ``ampyx_data.py``); the frame and
angle mapping; AD Jacobians against finite differences; the AP2 static-flight trim; and
the errors of bad data files.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.dynamics.kite_flex import dimensionless_groups, kite_flex
from laksa_ocp.inputs.aero_polynomial import read_polynomial_table
from laksa_ocp.inputs.kite_flex import read_parameters
from laksa_ocp.inputs.toml import read_toml
from laksa_ocp.mechanics import aero_polynomial as ap
from laksa_ocp.mechanics.atmosphere import isa_density_ratio
from laksa_ocp.registry import build_model, parameter_format
from laksa_ocp.resources import model_file

AP2 = model_file("kite_flex", "ap2")
AP2_OPTIONS = {
    "n_rods": 1,
    "wind": "shear_gust",
    "atmosphere": "isa",
    "deflection_rates": True,
    "drag_points": 5,
}


def ap2_model(**extra):
    """The AP2 build (options from the data file plus the benchmark's structure)."""
    fmt = parameter_format("kite_flex")
    model = build_model("kite_flex", **{**fmt.structure_options(AP2), **AP2_OPTIONS, **extra})
    return model, fmt.read(AP2, model.parameters)


@pytest.fixture(scope="module")
def trim_problem():
    pr = lk.load_problem("kite_flex/ap2_trim")
    return pr, pr.equilibrium()


# --- exact reduction to LAKSA's model ------------------------------------------------------


def laksa_as_polynomial(pr: lk.Problem) -> tuple[lk.Model, np.ndarray]:
    """The polynomial build equivalent to ``pr``'s LAKSA model and its parameter vector."""
    opts = {**pr.model.options, "aero": "polynomial", "aero_angles": "laksa"}
    model = kite_flex(**opts)
    given = dict(zip(pr.model.parameter_names, pr.p, strict=True))
    d = dimensionless_groups(given, opts["rotors"])
    short = {k.split(".")[1]: v for k, v in given.items() if k.startswith("aero.C")}
    short.update({k: float(d[k]) for k in ("Cmdelta_e", "Cydelta_r", "Cldelta_r", "Cndelta_r", "Cldelta_a")})
    values = ap.laksa_equivalent_values(short, cy_rudder_in_elevator_slot=opts["laksa_cy_slot"])
    values.update(
        {f"{ap.TABLE}.{k}": v for k, v in zip(ap.RANGE_PARAMETERS, (-0.5, 0.5, -0.5, 0.5), strict=True)}
    )
    values.update({k: v for k, v in given.items() if k in model.parameter_names})
    return model, lk.ParameterSet(model.parameters, values).vector()


@pytest.mark.parametrize("name", ["ground_gen", "fly_gen"])
def test_polynomial_model_reduces_exactly_to_laksa(name):
    """LAKSA's derivatives in the polynomial slots give LAKSA's right-hand side.

    ``fly_gen`` has 4 rotors, the shear-gust wind and nonzero control derivatives with
    LAKSA's CY slot quirk. The same operations are evaluated in the same order plus exact
    zeros, so the tolerance is 0: measured max |difference| = 0.0 at 10 random states with
    random controls (deflections included), for the RHS and for alpha, beta and the
    aerodynamic force and moment.
    """
    pr = lk.load_problem(f"kite_flex/{name}")
    model, p_poly = laksa_as_polynomial(pr)
    rng = np.random.default_rng(7)
    for _ in range(10):
        y = np.asarray(pr.model.trim_guess) + 0.3 * rng.standard_normal(model.n_states)
        u = 0.05 * rng.standard_normal(model.n_controls)
        np.testing.assert_array_equal(model.rhs(0.3, y, u, p_poly), pr.model.rhs(0.3, y, u, pr.p))
        a = model.evaluate_outputs(0.3, y, u, p_poly)
        b = pr.model.evaluate_outputs(0.3, y, u, pr.p)
        for key in ("alpha", "beta", "aero_force_body", "aero_moment_body"):
            np.testing.assert_array_equal(a[key], b[key])


# --- coefficients vs a hand computation of the AP2 table -------------------------------------


def ap2_by_hand(al, be, p, q, r, da, de, dr):
    """The AP2 polynomials typed out term by term (ampyx_data.py aero(), FRD axes)."""
    CX = -0.0293 + (0.4784 + 2.5549 * al) * al + (-0.6029 + 4.4124 * al) * q + (-0.0106 + 0.1115 * al) * de
    CY = (
        (-0.1855 - 0.0299 * al + 0.0936 * al**2) * be
        + (-0.1022 - 0.0140 * al + 0.0496 * al**2) * p
        + (0.1694 + 0.1368 * al) * r
        + (-0.0514 - 0.0024 * al + 0.0579 * al**2) * da
        + (0.10325 + 0.0268 * al - 0.1036 * al**2) * dr
    )
    CZ = (
        -0.5526
        + (-5.0676 + 5.7736 * al) * al
        + (-7.5560 + 0.1251 * al + 6.1486 * al**2) * q
        + (-0.315 - 0.0013 * al + 0.2923 * al**2) * de
    )
    Cl = (
        (-0.0630 - 0.0003 * al + 0.0312 * al**2) * be
        + (-0.5632 - 0.0247 * al + 0.2813 * al**2) * p
        + (0.1811 + 0.6448 * al) * r
        + (-0.2489 - 0.0087 * al + 0.2383 * al**2) * da
        + (0.00436 - 0.0013 * al) * dr
    )
    Cm = -0.0307 - 0.6027 * al + (-11.3022 - 0.0026 * al + 5.2885 * al**2) * q
    Cm += (-1.0427 - 0.0061 * al + 0.9974 * al**2) * de
    Cn = (
        (0.0577 - 0.0849 * al) * be
        + (-0.0565 - 0.9137 * al) * p
        + (-0.0553 + 0.0290 * al + 0.0257 * al**2) * r
        + (0.01903 - 0.1147 * al) * da
        + (-0.0404 - 0.0117 * al + 0.04089 * al**2) * dr
    )
    return np.array([CX, CY, CZ, Cl, Cm, Cn])


POINTS = [  # (alpha, beta) ratios, (p, q, r) rad/s, (delta_a, delta_e, delta_r) rad
    ((0.10, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.15, -0.2), (0.3, -0.2, 0.5), (0.1, -0.2, 0.3)),
    ((-0.08, 0.3), (-0.5, 0.4, -0.3), (-0.3, 0.4, -0.5)),
]


@pytest.mark.parametrize(("angles", "rates", "defl"), POINTS)
def test_ap2_coefficients_match_hand_computation(angles, rates, defl):
    """The module evaluates the data file's table as the formulas say, and the force and
    moment are q S (CX, CY, CZ) and q S (b Cl, c Cm, b Cn).

    Tolerance 1e-13 relative to the largest coefficient: the same polynomials in another
    order (Horner vs expanded), so only round-off differs.
    """
    values = read_polynomial_table(read_toml(AP2)[ap.TABLE]).parameter_values(2)
    table = ap.PolynomialTable.from_parameters(values, 2)
    u_air = 17.0
    v_air = u_air * np.array([1.0, angles[1], angles[0]])  # alpha = w/u, beta = v/u
    V = float(np.linalg.norm(v_air))
    b, c = 5.5, 3.0 / 5.5
    res = ap.polynomial_aerodynamics(
        table,
        ca.DM(v_air),
        ca.DM(rates),
        mu=0.5,
        span=b,
        chord=c,
        deflections=dict(zip(("aileron", "elevator", "rudder"), defl, strict=True)),
    )
    p_hat, q_hat, r_hat = rates[0] * b / (2 * V), rates[1] * c / (2 * V), rates[2] * b / (2 * V)
    want = ap2_by_hand(*angles, p_hat, q_hat, r_hat, *defl)
    got = np.asarray(res.coefficients).ravel()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.max(np.abs(want)))
    assert float(res.alpha) == pytest.approx(angles[0], rel=1e-15)
    assert float(res.beta) == pytest.approx(angles[1], rel=1e-15, abs=1e-300)
    np.testing.assert_allclose(np.asarray(res.force).ravel(), 0.5 * V**2 * want[:3], rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(res.moment).ravel(), 0.5 * V**2 * want[3:] * [b, c, b], rtol=1e-14, atol=1e-12
    )


def test_model_coefficient_output_uses_the_right_inputs():
    """Inside KiteFlex the polynomials see the model's own alpha, beta, body rates over the
    airspeed and the three deflections in their own slots (hand formula at the model's
    outputs). Tolerance 1e-12 relative: round-off of the state-to-airspeed chain."""
    model, params = ap2_model()
    p = params.vector()
    rng = np.random.default_rng(3)
    y = np.array(model.trim_guess)
    y[0], y[2] = 1.25, 0.12
    y[3:] += 0.05 * rng.standard_normal(model.n_states - 3)
    defl = {"aileron": 0.05, "elevator": -0.1, "rudder": 0.08}
    u = model.control_vector(defl, p)
    o = model.evaluate_outputs(0.0, y, u, p)
    V = o["airspeed"]
    pr, qr, rr = o["angular_velocity_body"] * np.array([5.5, 3.0 / 5.5, 5.5]) / (2 * V)
    want = ap2_by_hand(o["alpha"], o["beta"], pr, qr, rr, defl["aileron"], defl["elevator"], defl["rudder"])
    np.testing.assert_allclose(o["aero_coefficients"], want, rtol=0, atol=1e-12 * np.max(np.abs(want)))


# --- frames, angles, environment -----------------------------------------------------------


def test_frames_angles_and_wind_at_the_ap2_trim(trim_problem):
    """At rest in a horizontal wind the FRD airspeed is V (cos theta, 0, sin theta), so the
    ratio alpha = w/u is tan(theta); lift points up (aero force z < 0 with z down); the
    airspeed is the power-law wind 16 m/s (H/100 m)**0.15 at the kite. Tolerance 1e-12:
    round-off only, the equilibrium has zero kite velocity to the Newton residual (7e-13)."""
    pr, eq = trim_problem
    o = eq.outputs
    theta = eq.y[pr.model.state_index("theta")]
    assert o["alpha"] == pytest.approx(math.tan(theta), rel=1e-12)
    assert o["airspeed"] == pytest.approx(16.0 * (o["altitude"] / 100.0) ** 0.15, rel=1e-10)
    assert o["aero_force"][2] < 0
    assert o["aero_coefficients"][2] < 0  # CZ < 0: lift along -z_K


def test_isa_density_matches_the_benchmark_values():
    """rho(z)/rho_0 of the 'isa' atmosphere: the AP2 sheet's ISA values at 100 m and 200 m
    (1.21328 and 1.20164 kg/m^3 for rho_0 = 1.225), to their 6 printed digits."""
    for z, rho in ((100.0, 1.21328), (200.0, 1.20164)):
        assert 1.225 * float(isa_density_ratio(z, 9.81)) == pytest.approx(rho, abs=6e-6)


@pytest.mark.parametrize(
    ("control", "axis", "sign"),
    [("elevator", 1, -1.0), ("aileron", 0, -1.0), ("rudder", 2, -1.0)],
)
def test_positive_deflection_gives_the_data_moment_sign(trim_problem, control, axis, sign):
    """+elevator: nose-down pitching moment (Cm_de = -1.04/rad); +aileron: negative roll
    moment (Cl_da = -0.25/rad); +rudder: negative yaw moment (Cn_dr = -0.040/rad), as the
    data's coefficients say. The moment change matches q S l C_d(alpha) dd to 1e-9 relative
    (the deflection enters linearly, alpha is fixed), and the attitude acceleration has the
    same sign."""
    pr, eq = trim_problem
    m, p = pr.model, pr.p
    dd = math.radians(1.0)
    u1 = eq.controls.copy()
    u1[m.control_index(control)] += dd
    o0, o1 = m.evaluate_outputs(0.0, eq.y, eq.controls, p), m.evaluate_outputs(0.0, eq.y, u1, p)
    dM = o1["aero_moment_body"][axis] - o0["aero_moment_body"][axis]
    al = o0["alpha"]
    slope = {
        "elevator": -1.0427 - 0.0061 * al + 0.9974 * al**2,
        "aileron": -0.2489 - 0.0087 * al + 0.2383 * al**2,
        "rudder": -0.0404 - 0.0117 * al + 0.04089 * al**2,
    }[control]
    rho = 1.225 * float(isa_density_ratio(o0["altitude"], 9.81))
    qS = 0.5 * rho * o0["airspeed"] ** 2 * 3.0
    length = (5.5, 3.0 / 5.5, 5.5)[axis]
    assert np.sign(dM) == sign
    assert dM == pytest.approx(qS * length * slope * dd, rel=1e-9)
    rate = {0: "phi_dot", 1: "theta_dot", 2: "psi_dot"}[axis]
    accel = m.rhs(0.0, eq.y, u1, p)[m.state_index(rate)]
    assert np.sign(accel) == sign


# --- derivatives ----------------------------------------------------------------------------


def test_ad_jacobians_match_finite_differences():
    """d(RHS)/dy and d(RHS)/d(polynomial coefficients) by AD vs central differences near the
    AP2 trim. Step 1e-6: truncation ~1e-12, round-off ~1e-10 of the entries; tolerance
    1e-6 of the largest entry of the matrix (states) or of the column (coefficients)."""
    model, params = ap2_model()
    p = params.vector()
    y = np.array(model.trim_guess)
    y[0], y[2] = 1.28, 0.127
    y[3:] += 0.02 * np.random.default_rng(11).standard_normal(model.n_states - 3)
    u = model.control_vector({"elevator": -0.1, "aileron": 0.02, "rudder": -0.03}, p)
    ys, ps = ca.SX.sym("y", model.n_states), ca.SX.sym("p", model.n_parameters)
    g = model.ode(0.0, ys, u, ps)
    J = ca.Function("J", [ys, ps], [ca.jacobian(g, ys), ca.jacobian(g, ps)])
    A, B = (np.asarray(x) for x in J(y, p))
    h = 1e-6
    A_fd = np.column_stack(
        [
            (model.rhs(0.0, y + h * e, u, p) - model.rhs(0.0, y - h * e, u, p)) / (2 * h)
            for e in np.eye(y.size)
        ]
    )
    np.testing.assert_allclose(A, A_fd, rtol=0, atol=1e-6 * np.max(np.abs(A)))
    for name in ("aero_polynomial.Cm_elevator_0", "aero_polynomial.CZ_constant_1", "aero_polynomial.Cl_p_2"):
        k = model.parameter_names.index(name)
        e = np.zeros(p.size)
        e[k] = h
        col = (model.rhs(0.0, y, u, p + e) - model.rhs(0.0, y, u, p - e)) / (2 * h)
        np.testing.assert_allclose(B[:, k], col, rtol=0, atol=1e-6 * np.max(np.abs(col)))
        assert np.max(np.abs(col)) > 0


# --- the AP2 trim problem -------------------------------------------------------------------


def test_ap2_trim_converges_to_a_sane_static_flight(trim_problem):
    """The AP2 on 200 m of tether at elevator -6 deg, 16 m/s wind at 100 m.

    Regression values (this model's, [expected] of the problem) to 1e-7 relative: Newton
    converges to 7e-13 and the values are smooth in it. Sanity: alpha inside the data's
    range, tension above the benchmark's 50 N floor, vertical balance lift = weight +
    downward tether pull (1e-9 relative: the kite acceleration is zero to the residual),
    no sideslip. Modes: roll subsidence, short period and Dutch roll stable with plausible
    damping; the tether-pendulum modes are unstable (the tether acts at the centre of
    mass, so no bridle moment stabilises them).
    """
    pr, eq = trim_problem
    o, exp = eq.outputs, pr.expected
    assert eq.residual < 1e-10
    for key, name in (
        ("alpha_ratio", "alpha"),
        ("airspeed", "airspeed"),
        ("tension_ground", "tension_ground"),
    ):
        assert o[name] == pytest.approx(exp[key], rel=1e-7)
    assert o["altitude"] == pytest.approx(exp["altitude"], rel=1e-7)
    par = pr.parameters
    assert par["aero_polynomial.alpha_min"] < o["alpha"] < par["aero_polynomial.alpha_max"]
    assert o["tension_ground"] > 50.0 and o["tension_kite"] > 50.0
    assert abs(o["beta"]) < 1e-12
    weight = par["kite.mass"] * par["environment.gravity"]
    lift_up, tether_down = -o["aero_force"][2], o["tether_force_on_kite"][2]
    assert tether_down > 0
    assert lift_up == pytest.approx(weight + tether_down, rel=1e-9)
    lam = eq.eigenvalues / eq.time_scale  # 1/s
    fast = lam[np.abs(lam) > 1.0]
    assert np.all(fast.real < 0) and fast.size == 5  # roll (real) + short period + Dutch roll
    assert fast.real.min() < -5.0  # roll subsidence, time constant < 0.2 s
    zeta = [-z.real / abs(z) for z in fast if z.imag > 0]
    assert len(zeta) == 2 and all(0.2 < x < 0.6 for x in zeta)
    assert np.sum(lam.real > 0) == 5  # two pendulum pairs and the slow azimuth drift


def test_ap2_model_controls_and_rates():
    """Deflections are controls, with rates linked by ``derivative_of`` (for rate limits)."""
    model, _ = ap2_model()
    for name in ("aileron", "elevator", "rudder"):
        rate = model.controls[model.control_index(f"{name}_rate")]
        assert rate.derivative_of == name and rate.unit == "rad/s"
    assert model.options["aero"] == "polynomial" and model.options["aero_angles"] == "ratio"


# --- bad data files -------------------------------------------------------------------------


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = AP2.read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    return path


BAD = [
    ('frame = "frd"', 'frame = "flu"', "aero_polynomial.frame", "frd"),
    ('\nangles = "ratio"', '\nangles = "atan"', "aero_polynomial.angles", "ratio, laksa"),
    ("[aero_polynomial.Cn]", "[aero_polynomial.CQ]", "aero_polynomial.CQ", "CX, CY, CZ, Cl, Cm, Cn"),
    ("rudder = { value = [-0.0404", "delta_r = { value = [-0.0404", "aero_polynomial.Cn.delta_r", "rudder"),
    ("[-0.0293]", '["x"]', "aero_polynomial.CX.constant", "finite real number"),
    ("[-0.0293]", "[-29300.0]", "aero_polynomial.CX.constant", "[-10000, 10000]"),
    ("[-0.0293]", "[]", "aero_polynomial.CX.constant", "non-empty list"),
    ("value = [-6.0, 9.0]", "value = [9.0, -6.0]", "aero_polynomial.alpha_range", "-90 deg < lo < hi"),
    (
        'unit = "deg", source = "ampyx_ap2_settings.py aero validity, applied to the ratio w/u"',
        'unit = "m"',
        "aero_polynomial.alpha_range",
        "deg, rad",
    ),
    ('rates = "airspeed"\n', "", "aero_polynomial.rates", "airspeed, reference_speed"),
]


@pytest.mark.parametrize(("old", "new", "key", "allowed"), BAD)
def test_bad_data_files_give_clear_errors(tmp_path, old, new, key, allowed):
    """Each error names the file, the dotted key and what is allowed."""
    path = _variant(tmp_path, old, new)
    with pytest.raises(lk.ParameterError) as info:
        parameter_format("kite_flex").structure_options(path)
    msg = str(info.value)
    assert str(path) in msg and f"key '{key}'" in msg and allowed in msg


def test_data_and_build_mismatches_give_clear_errors(tmp_path):
    """A cubic term needs a degree-3 build (the loader picks it from the data); a polynomial
    file read for a LAKSA build, a LAKSA file read for a polynomial build and a rate
    normalisation that differs from the build's are errors naming the file and the key."""
    cubic = _variant(
        tmp_path, "alpha = { value = [0.4784, 2.5549]", "alpha = { value = [0.4784, 2.5549, 1.0]"
    )
    assert parameter_format("kite_flex").structure_options(cubic)["aero_degree"] == 3
    model, _ = ap2_model()
    with pytest.raises(lk.ParameterError, match=r"degree 3.*aero_degree >= 3"):
        read_parameters(cubic, model.parameters)
    with pytest.raises(lk.ParameterError, match=r"key 'aero_polynomial'.*aero = 'polynomial'"):
        read_parameters(AP2, kite_flex(n_rods=1).parameters)
    with pytest.raises(lk.ParameterError, match=r"missing table \[aero_polynomial\]"):
        read_parameters(model_file("kite_flex", "ground_gen"), model.parameters)
    with pytest.raises(lk.ParameterError, match=r"key 'aero_polynomial.rates'"):
        read_parameters(AP2, kite_flex(aero="polynomial", aero_angles="ratio", n_rods=1).parameters)


def test_drag_points_on_one_rod_equal_rods_of_a_straight_tether():
    """``drag_points = 5`` on one rod evaluates the drag where five aligned rods have their
    centres, with the same velocities and winds: on a straight rotating tether the total
    rod drag equals that of five rods to 1e-12 relative (round-off of two kinematic chains)."""
    one, par = ap2_model()
    five = build_model("kite_flex", **{**one.options, "n_rods": 5, "drag_points": 1})
    p1, p5 = par.vector(), read_parameters(AP2, five.parameters).vector()
    gamma, varphi, att = 1.2, 0.1, [0.1, 0.05, -0.2]
    rates, att_rates = [0.03, -0.02], [0.01, 0.02, -0.01]
    y1 = np.r_[gamma, varphi, att, rates, att_rates]
    y5 = np.r_[[gamma] * 5, [varphi] * 5, att, [rates[0]] * 5, [rates[1]] * 5, att_rates]
    d1 = one.evaluate_outputs(0.0, y1, np.zeros(one.n_controls), p1)["rod_drag"]
    d5 = five.evaluate_outputs(0.0, y5, np.zeros(five.n_controls), p5)["rod_drag"].reshape(5, 3).sum(axis=0)
    np.testing.assert_allclose(d1, d5, rtol=1e-12, atol=1e-12 * np.max(np.abs(d5)))
    assert np.max(np.abs(d5)) > 1.0  # N: a real load, not two zeros
