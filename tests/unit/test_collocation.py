"""The collocation layer on small models with known exact optima.

* Harmonic oscillator (no decisions): the mean of x^2 over [0, 1] is computed from the
  collocation polynomial; its error must fall at the order of the scheme.
* Minimum-energy transfer x'' = u from rest to rest: the exact optimum is J = 12
  (u = 6 - 12 t); with piecewise-constant decisions the objective error is O(h^2).
"""

from __future__ import annotations

import numpy as np
import pytest

from laksa_ocp.ocp import Bound, Collocation, Horizon, OcpSpec, SolverOptions, Term, Transcription, solve
from laksa_ocp.ocp.collocation import guess_from_samples
from laksa_ocp.ocp.scheme import collocation_scheme
from tests.toy_models import one_dof_model

OSC = one_dof_model("oscillator", lambda t, y, u: -y[0] + u[0])
DBL = one_dof_model("double_integrator", lambda t, y, u: u[0])
QUIET = SolverOptions(tol=1e-13, acceptable_tol=1e-12, print_level=0)


def test_scheme_coefficients():
    for scheme in ("radau", "legendre"):
        s = collocation_scheme(3, scheme)
        assert np.isclose(s.B.sum(), 1.0) and np.isclose(s.W.sum(), 1.0)
        assert np.isclose(s.D.sum(), 1.0)  # interpolation reproduces constants
        assert np.allclose(s.C.sum(axis=0), 0.0)  # derivative of a constant is 0
        # quadrature exact to its degree (2d-2 Radau, 2d-1 Legendre)
        deg = 2 * 3 - 2 if scheme == "radau" else 2 * 3 - 1
        assert np.isclose(s.W @ s.points[1:] ** deg, 1 / (deg + 1))


def _oscillator_error(N: int, d: int, scheme: str) -> float:
    spec = OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "x_squared"}),),
        periodic=False,
        initial={"x": 1.0, "x_dot": 0.0},
        collocation=Collocation(intervals=N, degree=d, scheme=scheme),
        solver=QUIET,
    )
    tr = Transcription(OSC, np.zeros(0), spec)
    g = guess_from_samples(tr, 1.0, lambda s: (np.array([np.cos(s), -np.sin(s)]), np.zeros(0)))
    sol = solve(tr, g, resimulation=False)
    assert sol.success, sol.status
    exact = 0.5 + np.sin(2.0) / 4
    return abs(sol.objective - exact)


@pytest.mark.parametrize("d,scheme", [(2, "radau"), (3, "radau"), (2, "legendre")])
def test_collocation_order_matches_scheme(d, scheme):
    Ns = [2, 4, 8]
    errs = [_oscillator_error(N, d, scheme) for N in Ns]
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    expected = collocation_scheme(d, scheme).order
    # the measured order approaches the scheme's as h -> 0 (tolerance 0.35 for the
    # pre-asymptotic coarse grids)
    assert orders[-1] > expected - 0.35, (errs, orders, expected)


def test_minimum_energy_transfer_converges_at_second_order():
    def J(N):
        spec = OcpSpec(
            horizon=Horizon(fixed=1.0),
            objective=(Term("mean_output", options={"output": "push_squared"}),),
            periodic=False,
            initial={"x": 0.0, "x_dot": 0.0},
            final={"x": 1.0, "x_dot": 0.0},
            free_controls=("push",),
            bounds=(Bound("push", -100, 100),),
            collocation=Collocation(intervals=N, degree=3),
            solver=QUIET,
        )
        tr = Transcription(DBL, np.zeros(0), spec)
        g = guess_from_samples(tr, 1.0, lambda s: (np.array([s, 0.0]), np.zeros(1)))
        sol = solve(tr, g)
        assert sol.success and sol.resimulation_error < 1e-8
        return sol.objective

    errs = [abs(J(N) - 12.0) for N in (4, 8, 16)]
    orders = np.log2(np.asarray(errs[:-1]) / np.asarray(errs[1:]))
    assert np.all(np.abs(orders - 2.0) < 0.1), (errs, orders)


def test_failed_solve_reports_violations_by_name():
    """An infeasible bound: the solve fails, keeps its iterate and names the culprit."""
    spec = OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "push_squared"}),),
        periodic=False,
        initial={"x": 0.0, "x_dot": 0.0},
        final={"x": 1.0, "x_dot": 0.0},
        free_controls=("push",),
        bounds=(Bound("push", -1.0, 1.0),),  # needs |u| >= 4 somewhere: infeasible
        collocation=Collocation(intervals=8, degree=2),
        solver=SolverOptions(max_iter=200),
    )
    tr = Transcription(DBL, np.zeros(0), spec)
    sol = solve(tr, guess_from_samples(tr, 1.0, lambda s: (np.array([s, 0.0]), np.zeros(1))))
    assert not sol.success
    assert sol.violations and any(
        "final" in n or "continuity" in n or "collocation" in n for n, _ in sol.violations
    )
    assert sol.nodes.X.shape == (8, 2, 3)
