"""Bundled equilibrium branches, validated independently of the continuation:

* every branch point is an equilibrium that :meth:`Problem.equilibrium` (an independent
  Newton on the full state, or the problem's own LAKSA procedure) finds at the same
  parameter value, to 1e-8;
* the Hopf point of the KiteFlex wind branch is confirmed by simulations of the
  nonlinear model just above and below it: a decaying, then a growing oscillation at the
  predicted frequency (within 5 %);
* the fold of the KiteAcrobat branch is confirmed by the loss of the solution beyond it.

Kernels are interpreted here (``compile=False``): compiling each model's residual
Jacobian costs tens of seconds on a fresh cache, more than these branches take.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.continuation import BranchOptions
from laksa_ocp.exceptions import ConvergenceError

#: agreement of a branch point with an independent equilibrium solve: both Newton
#: iterations stop at |g|_inf <= 1e-11, and the conditioning of these Jacobians turns
#: that into state differences far below 1e-8 away from folds
AGREEMENT = 1e-8


def _branch(name, **kw):
    prob = lk.load_problem(name)
    opts = dataclasses.replace(prob.branch_settings.options, compile=False, **kw)
    return prob, prob.branch(options=opts)


def _at(prob, branch, i):
    """The problem with the branch's parameter set to the value of point ``i``;
    returns it and the control overrides (a control branch) for its equilibrium."""
    v = float(branch.values[i])
    if branch.parameter in prob.model.control_names:
        return prob, {branch.parameter: v}
    p = dataclasses.replace(prob)
    p.parameters = prob.parameters.replace({branch.parameter: v})
    return p, None


def _regular(branch):
    return [i for i, k in enumerate(branch.kinds) if k == "regular"]


def _disagreement(prob, b, indices, from_default) -> tuple[float, float, int]:
    """Largest state difference between branch points and :meth:`Problem.equilibrium`
    at their parameter values: started from the previous point's state (another
    parameter value), and from the model's default guess where ``from_default(value)``
    (the ranges where that guess converges to this branch). Returns both and the count
    of default-guess checks."""
    worst_prev = worst_default = 0.0
    defaults = 0
    for i in indices:
        p, controls = _at(prob, b, i)
        eq = p.equilibrium(guess=b.y[i - 1], controls=controls)
        worst_prev = max(worst_prev, float(np.max(np.abs(eq.y - b.y[i]))))
        if from_default(b.values[i]):
            eq = p.equilibrium(controls=controls)
            worst_default = max(worst_default, float(np.max(np.abs(eq.y - b.y[i]))))
            defaults += 1
    return worst_prev, worst_default, defaults


#: where LAKSA's default guess converges to the branch (below 6 m/s it finds an
#: equilibrium below the ground)
KITE_SURF_DEFAULT = {"kite_surf/branch_wind_speed": lambda v: v >= 6.0, "kite_surf/branch_power_ratio": None}


@pytest.mark.parametrize("name", list(KITE_SURF_DEFAULT))
def test_kite_surf_branch_points_are_equilibria(name):
    """Every fourth point (the slow test below checks them all)."""
    prob, b = _branch(name)
    assert b.status == "completed" and len(b) > 20
    default = KITE_SURF_DEFAULT[name] or (lambda v: True)
    worst_prev, worst_default, n = _disagreement(prob, b, _regular(b)[1::4], default)
    assert worst_prev < AGREEMENT and n >= 3 and worst_default < AGREEMENT


@pytest.mark.slow
@pytest.mark.parametrize("name", list(KITE_SURF_DEFAULT))
def test_kite_surf_every_branch_point_is_an_equilibrium(name):
    prob, b = _branch(name)
    default = KITE_SURF_DEFAULT[name] or (lambda v: True)
    worst_prev, worst_default, n = _disagreement(prob, b, _regular(b)[1:], default)
    assert worst_prev < AGREEMENT and n > 10 and worst_default < AGREEMENT


def test_kite_surf_bifurcations():
    """Two Hopf points on the wind branch (the longitudinal oscillation is unstable
    between them) and one on the power-ratio branch; no fold."""
    _, b = _branch("kite_surf/branch_wind_speed")
    hopf = [h for h in b.bifurcations if h.kind == "hopf"]
    assert [h.kind for h in b.bifurcations] == ["hopf", "hopf"] and all(h.refined for h in hopf)
    assert 3.4 < hopf[0].value < 3.8 and 4.2 < hopf[1].value < 4.6
    for h in hopf:  # refined onto the imaginary axis
        assert abs(h.eigenvalue.real) < 1e-8 * abs(h.eigenvalue)
    _, b = _branch("kite_surf/branch_power_ratio")
    (h,) = b.bifurcations
    assert h.kind == "hopf" and 0.85 < h.value < 0.95


def test_kite_flex_tether_length_branch_matches_laksa_procedure():
    """Each point against LAKSA's ground-generation procedure (subset Newton on
    gamma_j, theta from LAKSA's own guess) at the same tether length."""
    prob, b = _branch("kite_flex/branch_tether_length")
    assert b.status == "completed" and bool(np.all(b.stable)) and bool(np.all(b.physical))
    worst = 0.0
    for i in _regular(b):
        p, _ = _at(prob, b, i)
        worst = max(worst, float(np.max(np.abs(p.equilibrium().y - b.y[i]))))
    assert worst < AGREEMENT


def _oscillation(tau, x):
    """Peak amplitudes and mean period (in tau) of a signal oscillating about zero,
    from its extrema (parabolic refinement)."""
    peaks, times = [], []
    for k in range(1, len(x) - 1):
        if abs(x[k]) >= abs(x[k - 1]) and abs(x[k]) > abs(x[k + 1]) and x[k] * x[k - 1] > 0:
            y0, y1, y2 = abs(x[k - 1]), abs(x[k]), abs(x[k + 1])
            d = 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
            peaks.append(y1 - 0.25 * (y0 - y2) * d)
            times.append(tau[k] + d * (tau[1] - tau[0]))
    half = np.diff(times)
    return np.array(peaks), 2.0 * float(np.mean(half))


def test_kite_flex_hopf_confirmed_by_simulation():
    """Below the Hopf wind speed the equilibrium's oscillation grows, above it decays,
    at the predicted frequency. Simulated 3 % on either side from the equilibrium
    displaced by 1e-4 along the critical eigenvector (real part): the pair's real parts
    there are about -0.017 and +0.016 1/s, so ten periods (80 s) shrink or grow the
    amplitude about threefold (measured 0.33 and 2.6), far beyond the 3 % the test
    asks and the integrator error (rtol 1e-10); the periods came out within 0.9 % of
    the predicted one."""
    prob, b = _branch("kite_flex/branch_wind_speed")
    hopf = [h for h in b.bifurcations if h.kind == "hopf" and h.value > 5.0]
    assert len(hopf) == 1 and hopf[0].refined
    h = hopf[0]
    assert 8.0 < h.value < 9.5
    k = int(np.argmax(np.abs(h.eigenvector)))
    for factor, grows in ((1.03, False), (0.97, True)):
        p = dataclasses.replace(prob)
        p.parameters = prob.parameters.replace({"environment.wind_speed": h.value * factor})
        eq = p.equilibrium()
        T = p.time_scale
        periods = 10
        end = periods * h.period / T
        x0 = eq.y + 1e-4 * np.real(h.eigenvector)
        traj = p.simulate(x0=x0, end=end, step=h.period / T / 60)
        assert traj.completed
        peaks, period_tau = _oscillation(traj.tau, traj.y[:, k] - eq.y[k])
        assert len(peaks) >= 2 * periods - 2
        first, last = np.mean(peaks[:4]), np.mean(peaks[-4:])
        assert (last > 1.03 * first) if grows else (last < first / 1.03)
        assert period_tau * T == pytest.approx(h.period, rel=0.05)


def test_kite_acrobat_branch_flags_compressed_lines():
    """Linearly stable all along, but beyond |delta| ~ 0.91 rad the inner line would
    push (the rigid-line model's tension is negative): flagged, never a valid trim."""
    prob, b = _branch("kite_acrobat/branch_line_difference")
    assert b.status == "completed" and bool(np.all(b.stable))
    tp, tm = b.outputs["tension_A+"], b.outputs["tension_A-"]
    np.testing.assert_array_equal(b.physical, (tp >= 0) & (tm >= 0))
    assert 0 < int(np.sum(~b.physical)) < len(b) // 2
    diff = b.abscissa.values(b)
    assert diff[0] < -4.5 and diff[-1] > 4.5 and np.all(np.diff(diff) > 0)
    # every point from the previous one; LAKSA's guess converges for |delta| <= 0.5 rad
    worst_prev, worst_default, n = _disagreement(prob, b, _regular(b)[1:], lambda v: abs(v) <= 0.5)
    assert worst_prev < AGREEMENT and n > 5 and worst_default < AGREEMENT


def test_kite_acrobat_fold_loses_the_solution_beyond_it():
    """Past the corner near 1.5 rad the branch comes back to a smooth fold near
    1.04 rad (a compressed-line equilibrium of the equations): two equilibria just above
    the fold's delta, none just below (Newton from the fold state fails)."""
    prob = lk.load_problem("kite_acrobat/branch_line_difference")
    b = prob.branch("delta", 0.0, 1.6, options=BranchOptions(compile=False, max_points=600))
    folds = [f for f in b.bifurcations if f.kind == "fold" and f.refined]
    assert folds
    f = folds[0]
    assert 1.0 < f.value < 1.1 and abs(f.eigenvalue) < 1e-8
    # the branch points on either side of the fold lie on the side with two solutions
    sign = 1.0 if b.values[f.index - 1] > f.value else -1.0
    assert sign * (b.values[f.index + 1] - f.value) > 0

    def beyond(j):
        return sign * (b.values[j] - f.value)

    # one arm's point 5e-4 rad or more past the fold, and the other arm's state at the
    # same delta interpolated between its bracketing points (where the continuation's
    # steps fall depends on round-off; Newton from a guess nearer the fold than its
    # target may be drawn to the other arm)
    jb = next(j for j in range(f.index + 1, len(b)) if beyond(j) >= 5e-4)
    target = float(b.values[jb])
    ja = next(j for j in range(f.index, -1, -1) if beyond(j) >= beyond(jb))
    w = (target - b.values[ja + 1]) / (b.values[ja] - b.values[ja + 1])
    guess_a = b.y[ja + 1] + w * (b.y[ja] - b.y[ja + 1])
    ya = prob.equilibrium(controls={"delta": target}, guess=guess_a).y
    yb = prob.equilibrium(controls={"delta": target}, guess=b.y[jb]).y
    assert np.max(np.abs(ya - yb)) > 1e-2  # two distinct equilibria (0.07 measured)
    below = f.value - sign * beyond(jb)
    for guess in (guess_a, f.y, b.y[jb]):
        with pytest.raises(ConvergenceError):
            prob.equilibrium(controls={"delta": float(below)}, guess=guess)


@pytest.mark.parametrize(
    "count", [pytest.param(4, id="four"), pytest.param(0, id="all", marks=pytest.mark.slow)]
)
def test_kite_elastic_train_branch_points_are_equilibria(count):
    """The two-kite train's points against LAKSA's procedure (symmetric stage, then the
    full Newton) from the model's guess at the same wind speed: ``count`` points spread
    along the branch (0: all of them)."""
    prob, b = _branch("kite_elastic/branch_wind_speed")
    assert b.status == "completed" and b.eigenvalues.shape == (len(b), 108)
    points = _regular(b)
    if count:
        points = [points[int(k)] for k in np.linspace(0, len(points) - 1, count)]
    worst = 0.0
    for i in points:
        p, _ = _at(prob, b, i)
        worst = max(worst, float(np.max(np.abs(p.equilibrium().y - b.y[i]))))
    assert worst < AGREEMENT
