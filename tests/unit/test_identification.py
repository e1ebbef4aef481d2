"""Identification on a forced, damped oscillator whose answer is known.

The synthetic flights are generated with the true coefficients, then noise with one
seed and one level; the estimator is told a different noise level and starts 30 % off.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from identification_models import TRUE, flight, oscillator, parameters

from laksa_ocp.exceptions import ParameterError
from laksa_ocp.identification import IdentificationOptions, identify, uncertainty
from laksa_ocp.inputs.parameters import load_parameters

FREE = ["plant.stiffness", "plant.damping", "plant.gain"]
NOISE_MADE = {"x": 0.01, "spring_force": "3%"}
NOISE_TOLD = {"x": 0.012, "spring_force": "3.5%"}  # stated a little above the truth


@pytest.fixture(scope="module")
def clean():
    return flight()


def _start(names, factor=1.3):
    return parameters({n: TRUE[n] * factor for n in names})


def test_identifiable_coefficients_are_recovered_within_two_sigma(clean):
    model, data = clean
    noisy = data.with_noise(NOISE_MADE, seed=5)
    res = identify(model, _start(FREE), noisy, FREE, ["x", "spring_force"], noise=NOISE_TOLD)
    assert res.success, res.message
    for j, n in enumerate(FREE):
        assert res.identifiable[j]
        # a meaningful check: the standard deviation is small, the error within 2 sigma
        assert res.std[j] < 0.02 * TRUE[n]
        assert abs(res.estimate[j] - TRUE[n]) < 2 * res.std[j], n
    # the noise was made 1/1.2 (x) and 1/1.17 (force) of what was told: chi2/dof near
    # 0.7, within the sampling scatter (~8 %) of ~320 residuals
    assert 0.55 < res.chi2 / res.degrees_of_freedom < 0.9
    # the collocated flight is the CVODES one to far below the 0.01 m noise
    assert res.interval_mismatch < 1e-3
    corr = res.correlation
    np.testing.assert_allclose(np.diag(corr), 1.0)
    assert np.all(np.abs(corr) <= 1 + 1e-12)
    np.testing.assert_allclose(corr, corr.T)


def test_scale_invariant_choice_is_reported_unidentifiable(clean):
    """With the position alone, scaling m, k, c and b together changes nothing: the
    estimator must say so and name that combination."""
    model, data = clean
    names = ["plant.mass", *FREE]
    res = identify(
        model, _start(names), data.with_noise({"x": 0.01}, seed=9), names, ["x"], noise={"x": 0.01}
    )
    assert res.success
    assert not res.identifiable.any()
    assert np.all(np.isinf(res.std))
    bad = res.uncertainty.unidentifiable_directions()
    assert len(bad) == 1
    w = np.abs(bad[0].weights)
    np.testing.assert_allclose(w, 0.5, atol=1e-6)  # equal relative changes of all four
    assert math.isinf(bad[0].relative_std)
    text = " ".join(res.identifiability_report())
    for short in ("mass", "stiffness", "damping", "gain"):
        assert f"d{short}/{short}" in text
    assert "UNIDENTIFIABLE" in res.summary()


def test_missing_samples_and_coarser_collocation(clean):
    model, data = clean
    noisy = data.with_noise(NOISE_MADE, seed=21)
    rng = np.random.default_rng(0)
    for k in ("x", "spring_force"):
        noisy.columns[k][rng.choice(len(noisy), 25, replace=False)] = np.nan
    fine, coarse = (
        identify(
            model,
            _start(FREE),
            noisy,
            FREE,
            ["x", "spring_force"],
            noise=NOISE_TOLD,
            options=IdentificationOptions(samples_per_interval=k),
        )
        for k in (1, 4)
    )
    assert fine.success and coarse.success
    assert sum(f.measured.size - np.isfinite(f.measured).sum() for f in fine.fits) == 50
    # 4 samples per interval changes the estimate by a small fraction of its std
    # (the discretisation error of degree-3 Radau over 0.2 s is far below the noise)
    assert np.all(np.abs(coarse.estimate - fine.estimate) < 0.1 * fine.std)
    for j, n in enumerate(FREE):
        assert abs(fine.estimate[j] - TRUE[n]) < 3 * fine.std[j]


def test_gauss_newton_reaches_the_same_optimum(clean):
    model, data = clean
    noisy = data.with_noise(NOISE_MADE, seed=5)
    exact = identify(model, _start(FREE, 1.1), noisy, FREE, ["x", "spring_force"], noise=NOISE_TOLD)
    gn = identify(
        model,
        _start(FREE, 1.1),
        noisy,
        FREE,
        ["x", "spring_force"],
        noise=NOISE_TOLD,
        options=IdentificationOptions(hessian="gauss-newton"),
    )
    assert gn.success
    # both solve the same problem to IPOPT's tolerance; the prior (1/start) differs
    # from the 30 % case only in its centre
    np.testing.assert_allclose(gn.estimate, exact.estimate, rtol=1e-6)


def test_standard_deviations_are_calibrated():
    """Over independent noise draws the errors scatter as the reported std says: the
    normalised errors have unit variance (here the estimator is told the true noise)."""
    model, data = flight(duration=4.0)
    z = []
    for seed in range(12):
        noisy = data.with_noise({"x": 0.01}, seed=100 + seed)
        res = identify(
            model,
            _start(FREE),
            noisy,
            FREE,
            ["x"],
            noise={"x": 0.01},
            options=IdentificationOptions(samples_per_interval=2),
        )
        assert res.success
        z.append((res.estimate - np.array([TRUE[n] for n in FREE])) / res.std)
    z = np.asarray(z).ravel()
    # 36 normalised errors: their mean square is chi2(36)/36, inside [0.45, 1.75] with
    # probability 0.99; a std off by a factor 1.5 would give 0.44 or 2.25
    assert 0.45 < np.mean(z**2) < 1.75


def test_result_files(clean, tmp_path):
    model, data = clean
    res = identify(model, _start(FREE), data.with_noise(NOISE_MADE, seed=5), FREE, ["x", "spring_force"])
    files = res.save(tmp_path)
    doc = json.loads(files["json"].read_text())
    for j, n in enumerate(FREE):
        assert doc["parameters"][n]["estimate"] == pytest.approx(res.estimate[j], rel=1e-15)
        assert doc["parameters"][n]["std"] == pytest.approx(res.std[j], rel=1e-15)
    assert doc["identifiability"]["singular_values"]
    # the identified set loads back as a parameter file, estimates in place
    loaded = load_parameters(files["parameters"], model.parameters)
    for j, n in enumerate(FREE):
        assert loaded[n] == res.estimate[j]
    assert loaded["plant.mass"] == TRUE["plant.mass"]
    assert files["plot"].stat().st_size > 10_000
    # the rate of the recorded control came from the data; without it, from a spline
    assert res.control_origin == {"push": "data", "push_rate": "data"}
    without_rate = data.select([n for n in data.names if n != "push_rate"])
    res2 = identify(model, _start(FREE), without_rate, FREE, ["x"], options=IdentificationOptions(max_iter=1))
    assert res2.control_origin["push_rate"] == "derivative of push"


def test_unidentifiable_json_is_valid(clean, tmp_path):
    model, data = clean
    names = ["plant.mass", *FREE]
    res = identify(model, _start(names), data, names, ["x"], noise={"x": 0.01})
    doc = json.loads(res.save_json(tmp_path / "r.json").read_text())
    assert doc["parameters"]["plant.mass"]["std"] is None
    assert doc["parameters"]["plant.mass"]["identifiable"] is False


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"free": ["plant.nothing"]}, "unknown parameter"),
        ({"free": ["plant.gain", "plant.gain"]}, "twice"),
        ({"signals": ["nothing"]}, "no state or output 'nothing'"),
        ({"signals": ["x_doubled"]}, "no column for measured signal"),
        ({"noise": {"x_dot": 1.0}}, "not measured"),
        ({"noise": {"x": "-3%"}}, "must be > 0"),
        ({"start": {"plant.gain": 1.0}, "bounds": {"plant.gain": (2.0, 4.0)}}, "outside its bounds"),
        ({"start": {"plant.mass": 1.0}}, "not free"),
    ],
)
def test_bad_requests_name_what_is_wrong(clean, kwargs, match):
    model, data = clean
    args = {"free": ["plant.gain"], "signals": ["x"], **kwargs}
    data = data.select(["x", "spring_force", "push", "push_rate"])
    with pytest.raises(ParameterError, match=match):
        identify(model, parameters(), data, **args)


def test_a_control_that_is_not_recorded_is_an_error(clean):
    model, data = clean
    with pytest.raises(ParameterError, match="control 'push'"):
        identify(model, parameters(), data.select(["x"]), ["plant.gain"], ["x"])


def test_uncertainty_of_a_known_sensitivity():
    """Two parameters, one initial-state column: the initial state mimics the first
    parameter exactly, so only the second is identifiable."""
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal(200), rng.standard_normal(200)
    S = np.column_stack([a, 50 * b, 2 * a])  # xi_1, xi_2, y0
    u = uncertainty(S, 2, np.array([2.0, 4.0]), np.array([2.0, 4.0]))
    assert not u.identifiable[0] and math.isinf(u.std[0])
    assert u.identifiable[1]
    # std of theta_2 = scale / |S_col| (column orthogonal to the rest up to sampling)
    expected = 4.0 / np.linalg.norm(50 * b - a * (a @ (50 * b)) / (a @ a))
    assert u.std[1] == pytest.approx(expected, rel=1e-9)
    assert len(u.unidentifiable_directions()) == 1


def test_oscillator_model_is_consistent():
    m = oscillator()
    assert m.parameter_names == list(TRUE)
