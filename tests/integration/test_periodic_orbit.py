"""Periodic orbits and Floquet multipliers (``laksa_ocp.periodic``).

* Closed-form cases built as tiny models: a damped oscillator driven through a first-order
  filter (a law state, ``x = [y; z]``) by a square wave (a law with breakpoints), whose orbit
  and multipliers follow from matrix exponentials; and an autonomous limit cycle (free period,
  phase condition, trivial multiplier).
* KiteFlex figure-of-eight steering (LAKSA Example_Steering_KF): the orbit from LAKSA's
  guess, its multipliers against the specification's prototype numbers, the exact monodromy
  against finite differences, and the half-period mirror symmetry.

Reference numbers: ``tests/data/kite_flex/Example_Steering_KF/`` (``periodic_orbit.json``:
LAKSA's guess and its one-period ode45 error; ``periodic_orbit_spec.json``: the spec's
section 18.4 numbers).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm

import laksa_ocp as lk
from laksa_ocp.cli import main
from laksa_ocp.laws import ControlLaw, LawContext, LawExpressions
from laksa_ocp.model import Model, Variable
from laksa_ocp.periodic import (
    FlowMap,
    PeriodicOptions,
    find_periodic_orbit,
    finite_difference_monodromy,
    floquet_multipliers,
    is_autonomous,
    monodromy,
)
from laksa_ocp.system import System
from tests.conftest import load_reference

# --- tiny models ------------------------------------------------------------------------


def tiny_model(name: str, rhs, n_states: int = 2) -> Model:
    """A model ``dy/dtau = rhs(y, u)`` with unit scales (SI = dimensionless)."""
    t = ca.SX.sym("t")
    y = ca.SX.sym("y", n_states)
    u = ca.SX.sym("u", 1)
    p = ca.SX.sym("p", 0)
    ydot = rhs(y, u)
    args = [t, y, u, p]
    return Model(
        name=name,
        states=tuple(Variable(f"y{k}", "length", f"state {k}") for k in range(n_states)),
        controls=(Variable("force", "acceleration", "applied acceleration"),),
        parameters=(),
        outputs=(Variable("y0_squared", "dimensionless", "y0^2"),),
        ode=ca.Function("ode", args, [ydot]),
        implicit=ca.Function("imp", args, [ca.SX.eye(n_states), ydot]),
        output_function=ca.Function("out", args, [y[0] ** 2]),
        scales=ca.Function("scales", [p], [1.0, 1.0, 1.0]),
        nominal_controls={"force": 0.0},
        citation="test model",
    )


OMEGA, ZETA, GAIN, FILTER, PERIOD = 1.3, 0.15, 2.0, 0.4, 3.0
OSCILLATOR = tiny_model(
    "oscillator", lambda y, u: ca.vertcat(y[1], -(OMEGA**2) * y[0] - 2 * ZETA * OMEGA * y[1] + u[0])
)


@dataclass(frozen=True)
class FilteredSquareWave(ControlLaw):
    """``force = GAIN z`` with ``dz/dtau = (s(tau) - z)/FILTER`` and ``s`` a square wave of
    period ``PERIOD`` (+1 on the first half, -1 on the second): one law state, and the
    right-hand side jumps at every half period."""

    state_names: tuple[str, ...] = ("z",)

    def build(self, ctx: LawContext) -> LawExpressions:
        tp = ctx.tau - ca.floor(ctx.tau / PERIOD) * PERIOD
        s = ca.if_else(tp < PERIOD / 2, 1.0, -1.0)
        return LawExpressions(u=GAIN * ctx.z[0], zdot=(s - ctx.z[0]) / FILTER)

    def period(self, model, p) -> float:
        return PERIOD

    def breakpoints(self, model, p, tau0, tau1) -> list[float]:
        k = np.arange(math.floor(2 * tau0 / PERIOD), math.ceil(2 * tau1 / PERIOD) + 1)
        return [float(b) for b in k * PERIOD / 2 if tau0 < b < tau1]


def closed_loop_matrices() -> tuple[np.ndarray, np.ndarray]:
    """``dx/dtau = A x + b s(tau)`` of the filtered-square-wave oscillator, ``x = [y; z]``."""
    A = np.array([[0.0, 1.0, 0.0], [-(OMEGA**2), -2 * ZETA * OMEGA, GAIN], [0.0, 0.0, -1.0 / FILTER]])
    return A, np.array([0.0, 0.0, 1.0 / FILTER])


def test_forced_oscillator_with_law_state_matches_closed_form():
    """Linear, so exact: the monodromy is ``expm(A T)``, the multipliers ``exp(lambda T)``
    for ``lambda = -zeta omega +- i omega sqrt(1 - zeta^2)`` and ``-1/FILTER``, and the orbit
    ``x0 = (I - E^2)^-1 (E g - g)`` with ``E = expm(A T/2)``, ``g`` the half-period response
    to ``s = +1``; by half-wave symmetry ``x(T/2) = -x0``. The guess is the origin, the period
    the law's. Tolerance 1e-8 (absolute; the orbit is O(1)): integrations at rtol = atol = 1e-10
    over 3 time constants, restarted at the jumps of the square wave."""
    system = System(OSCILLATOR, FilteredSquareWave())
    p = np.zeros(0)
    assert not is_autonomous(system)
    T = system.law.period(system.model, p)
    assert FlowMap(system).segments(p, T).tolist() == [0.0, 1.5, 3.0]
    orbit = find_periodic_orbit(system, np.zeros(3), T, p, options=PeriodicOptions(tol=1e-10))
    assert orbit.converged, orbit.message
    A, b = closed_loop_matrices()
    aug = np.zeros((4, 4))
    aug[:3, :3], aug[:3, 3] = A, b
    half = expm(aug * T / 2)
    E, g = half[:3, :3], half[:3, 3]
    x0 = np.linalg.solve(np.eye(3) - E @ E, E @ g - g)
    np.testing.assert_allclose(orbit.x0, x0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(orbit.monodromy, expm(A * T), rtol=0, atol=1e-8)
    xf, M = monodromy(system, orbit.x0, T, p, options=PeriodicOptions())
    np.testing.assert_array_equal(M, orbit.monodromy)  # the public function, same integrations
    assert np.max(np.abs(xf - orbit.x0)) == orbit.error
    wd = OMEGA * math.sqrt(1 - ZETA**2)
    lam = np.array([-ZETA * OMEGA + 1j * wd, -ZETA * OMEGA - 1j * wd, -1 / FILTER])
    mu = np.exp(lam * T)
    mu = mu[np.lexsort((-mu.imag, -np.abs(mu)))]
    np.testing.assert_allclose(orbit.floquet.multipliers, mu, rtol=0, atol=1e-8)
    # d(log mu) = d(mu)/mu: the exponent of the small multiplier (5.5e-4) is 2000x more sensitive
    np.testing.assert_allclose(orbit.floquet.exponents.real, lam.real[[0, 1, 2]], rtol=0, atol=1e-6)
    assert orbit.floquet.stable and orbit.floquet.trivial_index is None
    traj = orbit.trajectory
    k = int(np.argmin(np.abs(traj.tau - T / 2)))
    assert traj.tau[k] == pytest.approx(T / 2, abs=1e-12)
    np.testing.assert_allclose(traj.y[k], -x0, atol=1e-8)
    np.testing.assert_allclose(traj.y[-1], orbit.x0, atol=1e-8)
    assert traj.state_names == ["y0", "y1", "z"] and "force" in traj


def test_open_loop_sinusoid_period_and_steady_state():
    """The oscillator forced by ``OpenLoop`` ``force = a sin(W t)``: the law's period is
    ``2 pi / W``, and the orbit is the steady state ``Re(a/(omega^2 - W^2 + 2i zeta omega W)
    e^{iWt})`` shifted by -pi/2 (a sine). Tolerance 1e-8 absolute (integration at 1e-10)."""
    a, W = 0.7, 2.1
    law = lk.OpenLoop({"force": lk.Sinusoid(amplitude=a, omega=W)})
    system = System(OSCILLATOR, law)
    p = np.zeros(0)
    T = law.period(OSCILLATOR, p)
    assert T == pytest.approx(2 * math.pi / W, rel=1e-15)
    orbit = find_periodic_orbit(system, np.zeros(2), T, p, options=PeriodicOptions(tol=1e-10))
    assert orbit.converged
    H = a / (OMEGA**2 - W**2 + 2j * ZETA * OMEGA * W)  # x = Im(H e^{iWt})
    np.testing.assert_allclose(orbit.x0, [H.imag, (1j * W * H).imag], atol=1e-8)


def limit_cycle_model(a: float, b: float) -> Model:
    """``r' = a r (1 - r^2)``, ``theta' = 1 + b (r^2 - 1)`` in Cartesian coordinates."""

    def rhs(y, u):
        r2 = y[0] ** 2 + y[1] ** 2
        w = 1 + b * (r2 - 1)
        return ca.vertcat(a * y[0] * (1 - r2) - w * y[1], a * y[1] * (1 - r2) + w * y[0])

    return tiny_model("limit_cycle", rhs)


def test_autonomous_limit_cycle_free_period():
    """Circle r = 1 with period 2 pi; multipliers 1 (trivial, along the flow) and
    ``exp(-4 pi a)`` (radial: d(r')/dr = -2a). The guess is off the circle (r = 1.25) with a
    wrong period (5.5; the angular speed depends on r through b). BDF's global error over
    one turn is ~400x its tolerance here (measured |mu_trivial - 1| = 4e-8 at 1e-10, 1.5e-9
    at 1e-12), so we integrate at 1e-12; tolerances: period and radius 1e-8, multipliers 1e-8."""
    a = 0.1
    system = System(limit_cycle_model(a, b=0.5), lk.ConstantControls())
    p = np.zeros(0)
    assert is_autonomous(system)
    tight = PeriodicOptions(rtol=1e-12, atol=1e-12, tol=1e-10)
    orbit = find_periodic_orbit(system, np.array([1.25, 0.0]), 5.5, p, free_period=True, options=tight)
    assert orbit.converged, orbit.message
    assert orbit.initial_error > 0.1 and orbit.error <= 1e-10 and orbit.iterations >= 2
    assert orbit.period == pytest.approx(2 * math.pi, abs=1e-8)
    assert np.hypot(*orbit.x0) == pytest.approx(1.0, abs=1e-8)
    fl = orbit.floquet
    assert fl.autonomous and fl.trivial_error < 1e-8
    np.testing.assert_allclose(np.abs(fl.nontrivial), [math.exp(-4 * math.pi * a)], rtol=0, atol=1e-8)
    assert fl.stable and fl.spectral_radius < 1
    with pytest.raises(ValueError, match="autonomous"):
        find_periodic_orbit(System(OSCILLATOR, FilteredSquareWave()), np.zeros(3), PERIOD, p, True)


def test_failures_keep_the_last_iterate():
    """A capped Newton run reports ``max_iterations`` with its last (improved) iterate; a
    blow-up (``y' = y^2`` from 1 reaches infinity at tau = 1) reports ``integrator_failure``."""
    system = System(limit_cycle_model(0.1, 0.5), lk.ConstantControls())
    guess = np.array([1.25, 0.0])
    orbit = find_periodic_orbit(
        system, guess, 5.5, np.zeros(0), True, options=PeriodicOptions(max_iter=1), with_trajectory=False
    )
    assert orbit.status == "max_iterations" and orbit.iterations == 1 and not orbit.converged
    assert orbit.error < orbit.initial_error and not np.array_equal(orbit.x0, guess)
    assert orbit.floquet is not None and orbit.trajectory is None and len(orbit.history) == 2
    blow_up = System(
        tiny_model("blow_up", lambda y, u: ca.vertcat(y[0] ** 2, 0 * y[1])), lk.ConstantControls()
    )
    orbit = find_periodic_orbit(blow_up, np.array([1.0, 0.0]), 2.0, np.zeros(0))
    assert orbit.status == "integrator_failure" and "cvodes" in orbit.message
    np.testing.assert_array_equal(orbit.x0, [1.0, 0.0])


# --- KiteFlex figure-of-eight steering ------------------------------------------------


@pytest.fixture(scope="module")
def steering() -> lk.Problem:
    return lk.load_problem("kite_flex/steering")


@pytest.fixture(scope="module")
def orbit(steering):
    """The orbit from the problem's ``[periodic_orbit]`` section (guess: LAKSA's u0)."""
    return steering.periodic_orbit()


def spec_ref() -> dict:
    return load_reference("kite_flex", "Example_Steering_KF", "periodic_orbit_spec")


def test_steering_orbit_converges(steering, orbit):
    """Period from the law (2 (TL + TC) = 5.4), segments at the kinks of eta. LAKSA's guess
    has a periodicity error of 1.1654e-4 in an accurate integration (LAKSA ode45 at 1e-8;
    ours agrees to 1e-3 relative, measured 4e-5) and LAKSA's corrector stops below 2e-3. Newton with the
    exact monodromy reaches <= 1e-9 (the [periodic_orbit] tol; the floor set by the 1e-10
    integration is ~3e-10) in at most 2 steps (measured: 1 step, 5.9e-10)."""
    assert steering.law.period(steering.model, steering.p) == pytest.approx(5.4, rel=1e-15)
    assert FlowMap(steering.system).segments(steering.p, 5.4).tolist() == pytest.approx(
        [0, 1.2, 2.7, 3.9, 5.4]
    )
    assert orbit.converged, orbit.message
    assert orbit.period == pytest.approx(5.4, rel=1e-15)
    assert orbit.initial_error == pytest.approx(spec_ref()["laksa_tight_run"]["periodicity_error"], rel=1e-3)
    assert orbit.error <= 1e-9 and orbit.iterations <= 2
    assert orbit.error < 1e-5 * orbit.initial_error


def test_steering_orbit_close_to_laksa_initial_state(orbit):
    """LAKSA's corrector accepts its guess u0 unchanged (one-period ode45 error 3.8e-4 <
    Tol 2e-3), so u0 is LAKSA's corrected state. Its true periodicity error is 1.17e-4; the
    Newton correction is (I - M)^-1 (x(T) - x0), and with multipliers 3.37 (|1/(1 - mu)| =
    0.42), 0.28, 0.21 and ~0 the correction is of the same size. We allow 5e-4 (4x the
    guess's error, 4x below LAKSA's acceptance). Measured: 1.2e-4 (in psi_dot and phi_dot)."""
    ref = load_reference("kite_flex", "Example_Steering_KF", "periodic_orbit")
    u0 = np.asarray(ref["u0"])
    assert ref["corrector_would_accept_guess"] and ref["first_iterate_error"] < 2e-3
    assert np.max(np.abs(orbit.x0 - u0)) < 5e-4


def test_steering_floquet_multipliers(orbit):
    """The open-loop orbit is unstable, one multiplier ~3.37 (spec 18.4). LAKSA's multipliers
    were not computed (too slow in Octave); the spec's prototype ones come from a
    central-difference monodromy (h = 1e-6, CVODES 1e-10), whose entries carry ~tol/h = 1e-4
    relative noise: hence its 7 small multipliers of 1e-8..7e-4, and an error of a few 1e-4
    in the leading ones. Tolerance 1e-3 absolute for the three leading multipliers (measured
    3.0e-4, 1.5e-4, 9.5e-5); the other seven are below 1e-3 in both (ours ~1e-15: strongly
    damped modes, the frozen-time Jacobian at tau = 0.3 has real parts -32 to -363)."""
    fl = orbit.floquet
    ref = spec_ref()["prototype_floquet"]
    assert np.all(np.abs(fl.multipliers.imag[:3]) == 0)
    np.testing.assert_allclose(fl.multipliers.real[:3], ref["leading"], rtol=0, atol=1e-3)
    assert np.all(np.abs(fl.multipliers[3:]) < 1e-3) and max(ref["others_abs"]) < 1e-3
    assert not fl.stable and fl.spectral_radius == pytest.approx(3.373, abs=1e-3)
    assert fl.exponents[0].real == pytest.approx(math.log(abs(fl.multipliers[0])) / 5.4, rel=1e-14)


def test_steering_exact_monodromy_matches_finite_differences(steering, orbit):
    """Exact (forward sensitivities, rtol 1e-10) vs central differences with h = 1e-4 on
    integrations at 1e-12. The FD error is ~(integration error)/h plus O(h^2): measured
    9.6e-7 here, falling 10x per decade of integration tolerance (1.1e-4 at 1e-10, 8e-6 at
    1e-11), i.e. FD noise, while the exact monodromy changes by 7e-8 from 1e-10 to 1e-12.
    Tolerance 1e-5 absolute (max |M| = 8). Also the multipliers of the FD monodromy with
    the spec's settings (h = 1e-6, 1e-10) are off by ~1e-4 with spurious ~1e-3 ones."""
    p, x0 = steering.p, orbit.x0
    fd = finite_difference_monodromy(
        steering.system, x0, 5.4, p, h=1e-4, options=PeriodicOptions(rtol=1e-12, atol=1e-12)
    )
    assert np.max(np.abs(fd - orbit.monodromy)) < 1e-5
    coarse = finite_difference_monodromy(steering.system, x0, 5.4, p, h=1e-6)
    mu_fd = floquet_multipliers_from(coarse)
    assert 1e-5 < abs(mu_fd[0] - orbit.floquet.multipliers[0]) < 1e-3
    assert np.max(np.abs(mu_fd[3:])) > 1e-5  # spurious: noise of the FD entries


def floquet_multipliers_from(M: np.ndarray) -> np.ndarray:
    mu = np.linalg.eigvals(M)
    return mu[np.argsort(-np.abs(mu))]


def test_steering_half_period_mirror_symmetry(steering, orbit):
    """eta(tau + T/2) = -eta(tau) and the model is left-right symmetric (N_G = 0, no rotor),
    so the orbit satisfies x(T/2) = S x(0), S flipping varphi, psi, phi and their rates, phi
    modulo 2 pi (spec 18.4: to ~1e-4 for LAKSA's guess). On the corrected orbit it holds to
    the integration accuracy: tolerance 1e-7 (measured 3.4e-9, in psi_dot). Also the
    trajectory (restarted at the kinks, as the shooting, but a separate integration on the
    output grid) closes to 1e-8 (measured 2.8e-9, in theta_dot)."""
    traj = orbit.trajectory
    assert traj.completed and traj.tau[-1] == pytest.approx(5.4, abs=1e-12)
    k = int(np.argmin(np.abs(traj.tau - 2.7)))
    assert traj.tau[k] == pytest.approx(2.7, abs=1e-12)
    names = steering.system.state_names
    flip = np.array([-1.0 if n.split("_")[0] in ("varphi", "psi", "phi") else 1.0 for n in names])
    d = traj.y[k] - flip * orbit.x0
    i_phi = names.index("phi")
    d[i_phi] = (d[i_phi] + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(d)) < 1e-7
    # the same half-period state as the spec's prototype run from u0, to its ~1e-4 accuracy
    assert np.max(np.abs(traj.y[k] - spec_ref()["prototype_half_period"]["y"])) < 5e-4
    assert np.max(np.abs(traj.y[-1] - orbit.x0)) <= 1e-8
    assert np.min(traj["theta"]) < math.radians(-88)  # the orbit passes near gimbal lock


def test_free_period_refused_for_time_periodic_law(steering):
    with pytest.raises(ValueError, match="autonomous"):
        find_periodic_orbit(steering.system, steering.initial_state(), 5.4, steering.p, free_period=True)


def test_floquet_of_exact_orbit_through_public_function():
    """:func:`floquet_multipliers` on the analytic limit cycle detects autonomy itself
    (integration at 1e-12, tolerance 1e-8 as in the free-period test)."""
    system = System(limit_cycle_model(0.1, 0.5), lk.ConstantControls())
    tight = PeriodicOptions(rtol=1e-12, atol=1e-12)
    fl = floquet_multipliers(system, np.array([1.0, 0.0]), 2 * math.pi, np.zeros(0), options=tight)
    assert fl.autonomous and fl.trivial_error < 1e-8
    assert abs(fl.nontrivial[0]) == pytest.approx(math.exp(-0.4 * math.pi), abs=1e-8)


def test_periodic_orbit_section_is_read_strictly(tmp_path):
    """``[periodic_orbit]``: a period in seconds converts to tau; unknown keys and a period
    word other than "law" are errors naming the key; a problem whose law is not periodic
    and gives no period says so (before integrating anything)."""
    base = Path(lk.load_problem("kite_flex/steering").file).read_text().split("[periodic_orbit]")[0]
    good = tmp_path / "good.toml"
    good.write_text(base + '[periodic_orbit]\nperiod = { value = 10.0, unit = "s" }\nmax_iter = 3\n')
    pr = lk.load_problem(good)
    assert pr.periodic.period == pytest.approx(10.0 / pr.time_scale, rel=1e-14)
    assert pr.periodic.options.max_iter == 3 and pr.periodic.options.tol == PeriodicOptions().tol
    for body, key in (
        ('period = "once"', "periodic_orbit.period"),
        ("tolerance = 1e-9", "periodic_orbit.tolerance"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(base + "[periodic_orbit]\n" + body + "\n")
        with pytest.raises(lk.ProblemError, match=key.replace(".", r"\.")):
            lk.load_problem(bad)
    with pytest.raises(lk.ProblemError, match="no period"):
        lk.load_problem("kite_flex/ground_gen").periodic_orbit()


@pytest.mark.slow
def test_cli_periodic(capsys, tmp_path):
    out = tmp_path / "orbit.json"
    assert main(["periodic", "kite_flex/steering", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "converged" in text and "deg/s" in text and "UNSTABLE" in text and "3.37" in text
    data = json.loads(out.read_text())
    assert data["error"] <= 1e-9 and data["stable"] is False
