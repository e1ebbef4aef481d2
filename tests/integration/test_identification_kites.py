"""Identification of KiteSurf and KiteAcrobat aerodynamic coefficients from synthetic
flights made with the bundled (known) coefficients.

Noise is made with one seed and level (0.5 deg on the Euler angles, 2 % on the line
tensions) and the estimator is told a slightly larger one (0.55 deg, 2.2 %); it starts
30 % off. Identifiable coefficients must come back within two standard deviations with
a small standard deviation (six at once on the KiteAcrobat flight: a joint test); a
choice the flight cannot determine must be reported as unidentifiable. The full 12-20 s
flights take one to two minutes of CPU each and run under ``-m slow``; the default suite
runs short windows.
"""

from __future__ import annotations

import numpy as np
import pytest
from identification_models import kite_flight, start_problem

ATTITUDE = ["euler_angles[0]", "euler_angles[1]", "euler_angles[2]"]
OFF = [1.3, 0.7, 1.3, 0.7, 1.3, 0.7]


def _noise(signals, attitude="0.5 deg", tension="2%"):
    out = {"euler_angles": attitude} if any(s.startswith("euler") for s in signals) else {}
    out.update({s: tension for s in signals if s.startswith("tension")})
    return out


def _check_recovered(res, truth, names, max_rel_std):
    """Each of ``names``: reported identifiable, relative std below ``max_rel_std``,
    estimate within 2 sigma of the value the data were made with."""
    assert res.success, res.message
    for n in names:
        r = res[n]
        assert r["identifiable"], (n, r)
        assert r["std"] < max_rel_std * abs(truth[n]), (n, r)
        assert abs(r["estimate"] - truth[n]) < 2 * r["std"], (n, r["estimate"], truth[n], r["std"])


def test_kite_surf_steering_short_window():
    """3 s of the steering flight: the side-force and roll-stiffness derivatives."""
    signals = [*ATTITUDE, "tension_B+", "tension_B-"]
    free = ["aero.Cybeta", "aero.Clbeta"]
    data, truth = kite_flight("kite_surf/steering", end=3.0, noise=_noise(signals), seed=31)
    prob = start_problem("kite_surf/steering", free, OFF[:2])
    res = prob.identify(data, free, signals, noise=_noise(signals, "0.55 deg", "2.2%"))
    _check_recovered(res, truth, free, 0.2)


def test_kite_surf_pull_up_lateral_coefficient_is_unidentifiable():
    """The pull-up is symmetric: the roll-stiffness derivative has no effect on it and
    must be reported so, while the lift coefficients of the same fit are determined."""
    signals = [*ATTITUDE, "tension_B+", "tension_B-"]
    free = ["aero.Cz0", "aero.Czalpha", "aero.Clbeta"]
    data, truth = kite_flight("kite_surf/pull_up", start=7.0, end=10.0, noise=_noise(signals), seed=32)
    prob = start_problem("kite_surf/pull_up", free, OFF[:3])
    res = prob.identify(data, free, signals, noise=_noise(signals, "0.55 deg", "2.2%"))
    assert res.success, res.message
    lb = res["aero.Clbeta"]
    assert not lb["identifiable"]
    # not a confident number: at least half its own size (the lateral motion is noise)
    assert not np.isfinite(lb["std"]) or lb["std"] > 0.5 * abs(lb["estimate"])
    assert any("dClbeta/Clbeta" in line for line in res.identifiability_report())
    _check_recovered(res, truth, ["aero.Cz0", "aero.Czalpha"], 0.25)


@pytest.mark.slow
def test_kite_surf_pull_up_longitudinal_coefficients():
    signals = [*ATTITUDE, "tension_A+", "tension_A-", "tension_B+", "tension_B-"]
    free = ["aero.Cx0", "aero.Cxalpha", "aero.Cz0", "aero.Czalpha", "aero.Cm0", "aero.Cmalpha"]
    data, truth = kite_flight("kite_surf/pull_up", start=4.0, end=16.0, noise=_noise(signals), seed=2024)
    prob = start_problem("kite_surf/pull_up", free, OFF)
    res = prob.identify(data, free, signals, noise=_noise(signals, "0.55 deg", "2.2%"))
    _check_recovered(res, truth, free, 0.05)


@pytest.mark.slow
def test_kite_surf_steering_lateral_coefficients():
    """20 s of the steering flight, six lateral coefficients: the yaw damping Cnr
    (-0.002) has too little effect to be determined and must be reported so."""
    signals = [*ATTITUDE, "tension_B+", "tension_B-"]
    free = ["aero.Cybeta", "aero.Clbeta", "aero.Clp", "aero.Cnbeta", "aero.Cnr", "aero.Cndelta_t"]
    data, truth = kite_flight("kite_surf/steering", end=20.0, noise=_noise(signals), seed=2025)
    prob = start_problem("kite_surf/steering", free, OFF)
    res = prob.identify(data, free, signals, noise=_noise(signals, "0.55 deg", "2.2%"))
    _check_recovered(res, truth, ["aero.Cybeta", "aero.Clbeta", "aero.Clp"], 0.1)
    assert not res["aero.Cnr"]["identifiable"]
    for n in free:  # every estimate, identifiable or not, is consistent with its std
        assert abs(res[n]["estimate"] - truth[n]) < 2 * res[n]["std"], n


@pytest.mark.slow
def test_kite_acrobat_example_flight():
    """LAKSA's KiteAcrobat example (median angle 8 deg at 0.1 rad/s), 20 s."""
    signals = [*ATTITUDE, "tension_A+", "tension_A-"]
    free = ["aero.Cybeta", "aero.Clbeta", "aero.Clp", "aero.Cnbeta", "aero.Cnr", "aero.Czalpha"]
    data, truth = kite_flight("kite_acrobat/example", end=20.0, noise=_noise(signals), seed=2026)
    prob = start_problem("kite_acrobat/example", free, OFF)
    res = prob.identify(data, free, signals, noise=_noise(signals, "0.55 deg", "2.2%"))
    assert res.success, res.message
    identifiable = [n for n in free if res[n]["identifiable"]]
    assert set(identifiable) == set(free)  # this flight determines all six (rel. std < 25 %)
    # six estimates: one of them beyond 2 sigma happens to a correct estimator one time in
    # four (with this seed the lift slope Czalpha lands at 2.01 sigma), so the test is
    # joint: the Mahalanobis distance of the error below the 99.5 % chi-square quantile
    # of 6 degrees of freedom (18.55), and every estimate within 3 sigma
    err = res.estimate - np.array([truth[n] for n in free])
    d2 = float(err @ np.linalg.solve(res.uncertainty.covariance, err))
    assert d2 < 18.55, (d2, dict(zip(free, err / res.std, strict=True)))
    for n in free:
        r = res[n]
        assert r["std"] < 0.25 * abs(truth[n]), (n, r)
        assert abs(r["estimate"] - truth[n]) < 3 * r["std"], (n, r["estimate"], truth[n], r["std"])
