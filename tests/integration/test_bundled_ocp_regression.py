"""Every bundled optimal-control problem solved as its file declares, against its own
``[ocp.expected]`` band (slow: seconds to minutes of CPU per problem, tens of minutes
for the set).

A regression sweep: each file with an ``[ocp]`` table under ``problems/`` is solved from
its cold start with its declared grid, multistart and refinement (``Problem.solve()``,
what ``laksa-ocp optimize`` runs), and must converge to the figures its
``[ocp.expected]`` table states. A change anywhere below the problems (the model
builders, the transcription, the homotopy, the kernels, a refactor that only changes
the NLP's rounding) that moves a bundled optimum to another local optimum fails here
when it happens, not when someone next solves that file.

The bands are the files' own, each with its reason in the file's ``[ocp.expected]``
comment: ``rel_tol`` about ``objective`` (and ``period`` where stated) is the measured
spread of the local optima for the crosswind cycles (6 %), the AP2 cycle (6 %) and the
free-period KiteSurf sweep (1 %); a grid-convergence or reproducibility band for the
smaller problems (0.1-0.5 %); the KiteElastic train's ``objective_lower`` /
``objective_upper`` are bounds from physics (its equilibrium's tension, the tethers'
working load). Where a file is refined, ``objective_refined`` is checked if it states one,
``objective`` otherwise (the files state the figure of their declared solve there).

Problems known not to hold their band are ``xfail(strict=True)`` with the measured
reason, so that one that holds again is noticed and its entry removed.
"""

from __future__ import annotations

import math

import pytest

import laksa_ocp as lk
from laksa_ocp.inputs.toml import read_toml
from laksa_ocp.resources import bundled_problems, data_dir

#: bundled problems measured not to reach their ``[ocp.expected]`` band from their declared
#: start on this code, with the measurement (the reason of the ``xfail``)
KNOWN_NOT_TO_HOLD = {
    "kite_surf/mirrored_steering": (
        "does not converge from its declared start since 0b79982 (a bit-identical output "
        "refactor changed the NLP's rounding): Error_In_Step_Computation after 329 "
        "iterations of the free-period stage at 141.75 N, against the 159.02 N of its "
        "[ocp.expected] (its header)"
    ),
}


def _file_chain(name: str) -> list[dict]:
    """The bundled file ``name`` and the files it extends, read as TOML only (collecting
    this module builds no model)."""
    root = data_dir("problems")
    chain: list[dict] = []
    while name and len(chain) < 10:
        chain.append(read_toml(root / f"{name}.toml"))
        name = chain[-1].get("extends", "")
    return chain


def _ocp_table(name: str, key: str) -> dict | None:
    """``[ocp]`` (``key = ""``) or ``[ocp.<key>]`` of the bundled file, from the nearest
    file of its chain that declares it (a derived file's table replaces the base's)."""
    for data in _file_chain(name):
        ocp = data.get("ocp")
        if ocp is not None and (not key or key in ocp):
            return ocp[key] if key else ocp
    return None


def _cases() -> list:
    cases = []
    for name in bundled_problems():
        if _ocp_table(name, "") is None:
            continue
        marks = [pytest.mark.slow]
        if name in KNOWN_NOT_TO_HOLD:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_NOT_TO_HOLD[name]))
        cases.append(pytest.param(name, marks=marks, id=name))
    return cases


def _within(value: float, target: float, rel_tol: float) -> bool:
    return math.isfinite(value) and abs(value - target) <= rel_tol * abs(target)


def test_every_bundled_ocp_declares_a_band():
    """Each bundled OCP states an ``[ocp.expected]`` band the sweep can check (fast: the
    files are only read; ``load_problem`` reads the same table)."""
    for param in _cases():
        name = param.values[0]
        expected = _ocp_table(name, "expected") or {}
        two_sided = "objective" in expected and "rel_tol" in expected
        bounds = "objective_lower" in expected and "objective_upper" in expected
        assert two_sided or bounds, f"{name}: [ocp.expected] states no band ({expected})"


@pytest.mark.parametrize("name", _cases())
def test_bundled_ocp_reaches_its_expected_band(name):
    prob = lk.load_problem(name)
    expected = prob.ocp.expected
    sol = prob.solve()
    # the declared grid is the first record of the refinement's passes
    refined = len(sol.stats.get("refinement", {}).get("passes", ())) > 1
    found = f"{name}: {sol.status}, {sol.objective:.6g} at {sol.period:.5g} s"
    assert sol.success, found
    if "objective_lower" in expected:
        assert expected["objective_lower"] <= sol.objective <= expected["objective_upper"], found
    if "objective" in expected:
        rel_tol = expected["rel_tol"]
        target = expected["objective"]
        if refined:
            target = expected.get("objective_refined", target)
        assert _within(sol.objective, target, rel_tol), f"{found}; expected {target} +- {rel_tol:.1%}"
        if "period" in expected:
            assert _within(sol.period, expected["period"], rel_tol), (
                f"{found}; expected a period of {expected['period']} s +- {rel_tol:.1%}"
            )
