"""The compiled path (laksa_ocp.native) against LAKSA and against the interpreter.

The rest of the suite runs the model functions in CasADi's interpreter (see
tests/conftest.py); these tests ask for compiled functions explicitly and hold them to
the same LAKSA tolerances as the interpreted tests (tests/integration/test_kite_surf.py,
test_kite_flex.py, whose docstrings give the reasons). They are skipped without a C
compiler, where the compiled path is the interpreter.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp import native
from laksa_ocp.ocp.flight import FlightOptions, Flyer
from laksa_ocp.ocp.optimal_law import OptimalControlLaw
from laksa_ocp.ocp.reference import OptimalOrbit
from laksa_ocp.ocp.tvlqr import LqrOptions, gains_for_folder, load_gains, periodic_lqr
from laksa_ocp.system import System
from tests.conftest import complex_array, load_reference, sort_eigenvalues
from tests.toy_models import one_dof_model, push_orbit

pytestmark = pytest.mark.skipif(native.c_compiler() is None, reason="no C compiler on this machine")

PU = "Example_Pull_Up_KS"


@pytest.fixture(scope="module")
def pull_up():
    prob = lk.load_problem("kite_surf/pull_up")
    prob.sim_options = replace(prob.sim_options, compiled=True)
    prob.trim_options = replace(prob.trim_options, compiled=True)
    return prob


def test_pull_up_trajectory_matches_laksa_compiled(pull_up):
    ref = load_reference("kite_surf", PU, "trajectory")
    tr = pull_up.simulate()
    assert tr.meta["compiled"] is True
    assert tr.completed and np.isclose(tr.tau[-1], 15.0)
    idx = np.searchsorted(tr.tau, np.asarray(ref["t"]) - 1e-9)
    # the finite-difference Newton matrix changes the path at the integrator tolerance
    # only: the same 1e-6 as the interpreted test
    assert np.abs(tr.y[idx] - np.asarray(ref["state"])).max() < 1e-6
    # symmetric inputs still keep the motion exactly symmetric
    assert np.max(np.abs(tr.y[:, [0, 2, 4, 5, 7, 9]])) == 0.0
    lam_ref = np.asarray(ref["post_dim"]["Lambda"])[:, 0]
    assert np.allclose(tr["tension_A+"][idx], lam_ref, rtol=1e-5)
    assert np.max(tr["newton_euler_error"]) < 1e-11


def test_compiled_signals_equal_the_interpreted_ones(pull_up):
    """The same expression graph in C and in the virtual machine, at the same states:
    equal to round-off (1e-12 of each signal's largest magnitude)."""
    tr = pull_up.simulate(end=1.0, step=0.01)
    system = pull_up.system
    a = system.kernels(True).signal_table(tr.tau, tr.y, pull_up.p)
    b = system.kernels(False).signal_table(tr.tau, tr.y, pull_up.p)
    assert system.kernels(True).compiled and not system.kernels(False).compiled
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    assert np.all(np.abs(a - b) <= 1e-12 * scale)
    alt = system.kernels(True).altitudes(tr.tau, tr.y, pull_up.p)
    np.testing.assert_allclose(alt * pull_up.model.reference_scales(pull_up.p)[0], tr["altitude"], rtol=1e-12)


def test_compiled_trajectory_signals_equal_the_interpreted_ones(pull_up):
    """Signals written in SI by the compiled scattered loop and by the interpreted
    table path, at the same states: the same products of the same values (round-off
    of the compiled/interpreted difference only, 1e-12 of each signal's magnitude)."""
    from laksa_ocp.simulate import trajectory_from_states

    tr = pull_up.simulate(end=0.5, step=0.01)
    a = trajectory_from_states(pull_up.system, pull_up.p, tr.tau, tr.y, compiled=True)
    b = trajectory_from_states(pull_up.system, pull_up.p, tr.tau, tr.y, compiled=False)
    assert list(a.signals) == list(b.signals)
    for name, va in a.signals.items():
        vb = b.signals[name]
        assert va.shape == vb.shape, name
        assert np.all(np.abs(va - vb) <= 1e-12 * max(np.max(np.abs(vb)), 1e-300)), name


def test_equilibrium_and_eigenvalues_match_laksa_compiled(pull_up):
    eq = pull_up.equilibrium()
    ref = load_reference("kite_surf", PU, "equilibrium")
    assert np.max(np.abs(eq.y - ref["u0_ctr0"])) < 1e-8
    J = load_reference("kite_surf", PU, "jacobian")["ctr0"]
    lam = sort_eigenvalues(complex_array(J["eig"]["eigenvalues"]))
    assert (np.abs(sort_eigenvalues(eq.eigenvalues) - lam) / np.abs(lam)).max() < 1e-5
    # compiled and interpreted Newton: the same iterates to round-off
    interp = lk.load_problem("kite_surf/pull_up")
    interp.trim_options = replace(interp.trim_options, compiled=False)
    eq_i = interp.equilibrium()
    assert np.max(np.abs(eq.y - eq_i.y)) < 1e-12
    assert np.max(np.abs(eq.jacobian - eq_i.jacobian)) <= 1e-12 * np.max(np.abs(eq_i.jacobian))


def test_ground_contact_on_the_compiled_path(pull_up):
    """The altitude-only check stops a diverging run at the first point below ground."""
    x0 = pull_up.initial_state().copy()
    x0[0] += 1e-3  # the symmetric trim is laterally unstable
    tr = pull_up.simulate(x0=x0, end=40.0, step=0.01)
    assert tr.status == "ground_contact", tr.message
    assert tr["altitude"][-1] <= 0 < tr["altitude"][-2]


def test_kite_flex_trajectory_matches_laksa_compiled():
    """Ground-gen kite on three rods; tolerance as test_kite_flex's (2e-3 of each state's
    largest magnitude: the reference is a default-tolerance ode45 run)."""
    prob = lk.load_problem("kite_flex/ground_gen")
    tr = load_reference("kite_flex", "Example_GroGen_KF", "trajectory")
    t, Y = np.asarray(tr["t"]), np.asarray(tr["state"])
    traj = prob.simulate(end=float(t[-1]), options=replace(prob.sim_options, compiled=True))
    assert traj.completed and traj.meta["compiled"] is True
    idx = np.rint(t / prob.tau_step).astype(int)
    assert np.all(np.abs(traj.y[idx] - Y) <= 2e-3 * np.max(np.abs(Y), axis=0) + 1e-6)


# --- optimal laws: segment form, TV-LQR saved with the law ---------------------------------


def _oscillator_orbit() -> OptimalOrbit:
    """A periodic reference for a forced oscillator: decisions on 6 intervals follow a
    sine, the nodes a cosine. It is not a solution of the dynamics; the law and its gains
    only need polynomials to follow and a linearisation along them."""
    model = one_dof_model(
        "forced_oscillator", lambda t, y, u: -y[0] - 0.1 * y[1] + u[0], outputs=("x_squared",)
    )
    N, d, T = 6, 3, 6.0
    V = 0.3 * np.sin(2 * np.pi * (np.arange(N) + 0.5) / N)[:, None]
    X = np.zeros((N, 2, d + 1))
    X[:, 0, :] = 0.2 * np.cos(2 * np.pi * np.arange(N) / N)[:, None]
    return push_orbit(model, X, V, T, d)


def test_segment_form_flies_like_the_global_law():
    """The law with each interval's polynomials as parameters and the law selecting its
    interval symbolically among all of them are the same arithmetic: the flights agree
    to the integrator tolerance (1e-10), compiled and interpreted."""
    orbit = _oscillator_orbit()
    opts = LqrOptions(state_scales={"x": 1.0, "x_dot": 1.0}, decision_scales={"push": 1.0})
    law = OptimalControlLaw(orbit, periodic_lqr(orbit, opts))
    glob = type("GlobalLaw", (OptimalControlLaw,), {"segment_form": None})(orbit, law.gains)
    x0 = orbit.x0() + np.array([0.05, -0.02])
    runs = {}
    for compiled in (False, True):
        fo = FlightOptions(rtol=1e-12, atol=1e-14, compiled=compiled)
        seg = Flyer(System(orbit.model, law), fo)
        assert seg.segments is not None
        runs[compiled] = seg(x0, orbit.p, 0.3, 2 * orbit.period)
        assert runs[compiled].trajectory.meta["compiled"] is compiled
    ref = Flyer(System(orbit.model, glob), FlightOptions(rtol=1e-12, atol=1e-14, compiled=False))
    assert ref.segments is None
    g = ref(x0, orbit.p, 0.3, 2 * orbit.period)
    for f in runs.values():
        np.testing.assert_allclose(f.boundary_states, g.boundary_states, rtol=0, atol=1e-9)
        for name in ("push", "x_squared"):
            np.testing.assert_allclose(f.trajectory[name], g.trajectory[name], rtol=0, atol=1e-9)


def test_gains_are_saved_with_the_law_and_read_back(tmp_path):
    orbit = _oscillator_orbit()
    opts = LqrOptions(state_scales={"x": 1.0, "x_dot": 1.0}, decision_scales={"push": 1.0})
    assert load_gains(tmp_path, orbit, opts) is None
    built, loaded = gains_for_folder(tmp_path, orbit, opts)
    assert not loaded and (tmp_path / "gains.npz").exists()
    again, loaded = gains_for_folder(tmp_path, orbit, opts)
    assert loaded
    for tau in np.linspace(0.0, 2 * orbit.period, 13):
        np.testing.assert_array_equal(again.matrix(tau), built.matrix(tau))
    assert again.converged == built.converged and again.substeps == built.substeps
    # other weights or another orbit: not these gains
    assert load_gains(tmp_path, orbit, replace(opts, input_weight=0.1)) is None
    other = _oscillator_orbit()
    other.nodes.V[0, 0] += 1e-3
    assert load_gains(tmp_path, other, opts) is None
    (tmp_path / "gains.npz").write_bytes(b"not an archive")
    assert load_gains(tmp_path, orbit, opts) is None
