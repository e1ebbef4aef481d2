"""The KiteSurf steering optimum under round-off in its cold start.

Reproducibility on any machine (issue 14 item 7): another BLAS kernel or CPU rounds the
path differently, which a perturbation of the cold start by 1e-12 relative reproduces on
one machine (:func:`laksa_ocp.ocp.multistart.perturbed_sampler`). The optimum from a
perturbed start must lie within 0.5 % of the file's declared-grid optimum
(``[ocp.expected]``), the band a bundled problem's optimum must hold (measured: seeds 1
and 2 at 141.07 N, the declared start 141.071 N interpreted; with compiled kernels the
declared start does not converge on one machine, bench/ap2_reproducibility.md, fourth
round).
"""

from __future__ import annotations

import pytest

import laksa_ocp as lk
from laksa_ocp.ocp.problem_setup import solve_problem

#: the reproducibility band of a bundled problem's optimum (relative)
SAME_OPTIMUM = 5e-3


@pytest.mark.slow  # one solve with its build: ~20 s of CPU, minutes on a loaded machine
def test_optimal_steering_under_rounding():
    prob = lk.load_problem("kite_surf/optimal_steering")
    sol = solve_problem(prob, refine=0, perturbation=1e-12, seed=1)
    assert sol.success, sol.summary()
    assert sol.objective == pytest.approx(prob.ocp.expected["objective"], rel=SAME_OPTIMUM)
