"""A reduced-model cold start: the point-mass AP2 optimum mapped to KiteFlex states
(``[ocp.guess] from = "reduced_model"``, :mod:`laksa_ocp.ocp.reduced_start`)."""

from __future__ import annotations

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.problem_setup import sampled_guess

GUESS = (
    'extends = "kite_flex/ap2_pumping"\n[ocp]\nhorizon = { guess = { value = 34.69, unit = "s" }, '
    'lower = { value = 20.0, unit = "s" }, upper = { value = 70.0, unit = "s" } }\n'
    '[ocp.guess]\nfrom = "reduced_model"\nproblem = "point_mass/ap2_pumping"\nlift_curve = [0.5526, 5.0676]\n'
)


pytestmark = pytest.mark.slow  # the point-mass solve and the AP2 build: 15-20 s of CPU


@pytest.fixture(scope="module")
def mapped(tmp_path_factory):
    """The KiteFlex AP2 problem started from the point-mass AP2 optimum (solved here:
    a few seconds of CPU), and that optimum."""
    f = tmp_path_factory.mktemp("reduced") / "ap2_reduced.toml"
    f.write_text(GUESS)
    prob = lk.load_problem(f)
    reduced = lk.load_problem("point_mass/ap2_pumping")
    sol = reduced.solve(refine=0)
    assert sol.success, sol.status
    sample, x0 = sampled_guess(prob, prob.ocp)
    return prob, sol, sample


def test_the_point_mass_cycle_is_inside_its_band(mapped):
    """The reduced optimum: positive mean winch power, inside its file's band, at the
    1800 N tension cap and the 100 m altitude floor (its bounds hold at the nodes)."""
    _, sol, _ = mapped
    expected = lk.load_problem("point_mass/ap2_pumping").ocp.expected
    assert sol.objective == pytest.approx(expected["objective"], rel=expected["rel_tol"])
    sig = sol.trajectory.signals
    assert sig["tension_tether"].max() <= 1800.0 * (1 + 1e-6)
    assert sig["altitude"].min() >= 100.0 * (1 - 1e-6)


def test_kiteflex_guess_flies_the_point_mass_orbit(mapped):
    """Sampled at the reduced optimum's nodes, the KiteFlex start puts the kite where the
    point mass is seen from the anchor, the rod as long as the point mass's natural tether
    length (its stretch, up to 6 % at the 1800 N cap, is not carried over; 1 mm bridle), reels at
    its speed (the chain states are its signals), flies at the angle of attack
    of its lift coefficient on the declared lift curve (0.1 deg: the interpolations, and
    the 1 mm bridle turning with the kite), and winds the heading
    once per period. (The tolerances of the positions: the linear interpolations of
    the start.)"""
    prob, sol, sample = mapped
    m, p = prob.model, prob.p
    tau_s = m.reference_scales(p)[1]
    sig = sol.trajectory.signals
    horizon = prob.ocp.horizon_guess_tau
    assert horizon * tau_s == pytest.approx(sol.period, rel=1e-12)  # both 34.69 s
    t_nodes = (sol.trajectory.tau - sol.trajectory.tau[0]) * sol.trajectory.time_scale
    names = prob.ocp.spec.free_controls
    assert "reel_out" in names
    n = m.n_states
    for k in range(0, len(t_nodes) - 1, 7):
        x, v = sample(t_nodes[k] / tau_s)
        u = np.zeros(m.n_controls)
        u[m.control_index("reel_out")] = x[n]
        u[m.control_index("reel_out_rate")] = x[n + 1]
        o = m.evaluate_outputs(t_nodes[k] / tau_s, x[:n], u, p)
        r_kf, r_pm = o["position_kite"], sig["position"][k]
        e_kf, e_pm = r_kf / np.linalg.norm(r_kf), r_pm / np.linalg.norm(r_pm)
        # the start interpolates the optimum linearly twice (its nodes to 256 uniform
        # samples, those to the asked time): measured up to 6.5e-4 rad; 0.1 deg allowed
        assert np.linalg.norm(e_kf - e_pm) < 2e-3
        assert np.linalg.norm(r_kf) == pytest.approx(sig["tether_length"][k], abs=0.05)
        assert x[n + 1] * 200.0 / tau_s == pytest.approx(sig["reel_out_rate"][k], abs=0.02)
        alpha = (sig["lift_coefficient"][k] - 0.5526) / 5.0676
        assert o["alpha"] == pytest.approx(np.tan(alpha), abs=2e-3)  # the AP2's alpha is w/u
    x_start, _ = sample(0.0)
    x_end, _ = sample(horizon)
    psi = m.state_index("psi")
    assert x_end[psi] - x_start[psi] == pytest.approx(-2 * np.pi, abs=1e-9)
