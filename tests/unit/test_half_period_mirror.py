"""The half-period mirror constraint ``x(T/2) = S x(0)`` of ``[ocp] half_period_mirror``
on a spring ``x'' = -x + u`` held periodic over ``T = 1`` with ``x(0) = 1`` and minimum
control energy. Without the mirror holding ``x = 1`` (``u = 1``, cost 1) is feasible and
the optimum costs at most that; with ``x`` and ``x'`` mirrored a swing from ``+1`` to
``-1`` in half a period is forced.
The problem is convex (linear dynamics, quadratic cost), so its optimum is unique; the
mirror image of a feasible orbit shifted by ``T/2`` is feasible with the same cost, so
the optimum is symmetric at every node, although the constraint holds at one node."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import laksa_ocp as lk
from laksa_ocp.exceptions import ProblemError
from laksa_ocp.ocp import Collocation, Horizon, OcpSpec, SolverOptions, Term, Transcription, solve
from laksa_ocp.ocp.collocation import guess_from_samples
from tests.toy_models import one_dof_model

SPRING = one_dof_model("spring", lambda t, y, u: -y[0] + u[0])
QUIET = SolverOptions(tol=1e-12, acceptable_tol=1e-10, print_level=0)


def spec(N: int = 10, **kw) -> OcpSpec:
    return OcpSpec(
        horizon=Horizon(fixed=1.0),
        objective=(Term("mean_output", options={"output": "push_squared"}),),
        periodic=True,
        initial={"x": 1.0},
        free_controls=("push",),
        collocation=Collocation(intervals=N, degree=3),
        solver=QUIET,
        **kw,
    )


def solved(s: OcpSpec):
    tr = Transcription(SPRING, np.zeros(0), s)
    g = guess_from_samples(tr, 1.0, lambda tau: (np.array([np.cos(2 * np.pi * tau), 0.0]), np.zeros(1)))
    sol = solve(tr, g, resimulation=False)
    assert sol.success, sol.summary()
    return sol


def test_mirror_forces_the_swing_and_the_optimum_is_symmetric():
    free = solved(spec())
    # without the mirror: no dearer than holding x = 1 by u = 1 (mean u^2 = 1)
    assert free.objective <= 1.0 + 1e-9
    mirrored = solved(spec(half_period_mirror=("x", "x_dot")))
    X = mirrored.nodes.X  # (N, nx, d + 1)
    N = X.shape[0]
    # the constraint itself, at the node T/2 (equality: to IPOPT's tolerance)
    np.testing.assert_allclose(X[N // 2, :, 0], -X[0, :, 0], atol=1e-9)
    # the consequence: the whole orbit is antisymmetric, x(t + T/2) = -x(t) at every node
    np.testing.assert_allclose(X[N // 2 :], -X[: N // 2], atol=1e-7)
    # and swinging costs energy: far above the static hold
    assert mirrored.objective > 10.0 * free.objective


def test_mirror_needs_a_boundary_at_half_the_horizon():
    with pytest.raises(ValueError, match="half the horizon"):
        Transcription(SPRING, np.zeros(0), spec(N=9, half_period_mirror=("x",)))
    grid = Collocation(4, 3, grid=(0.3, 0.3, 0.2, 0.2))
    uneven = replace(spec(N=4, half_period_mirror=("x",)), collocation=grid)
    with pytest.raises(ValueError, match="half the horizon"):
        Transcription(SPRING, np.zeros(0), uneven)


def test_mirror_names_are_checked(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(
        'extends = "kite_surf/mirrored_steering"\n[ocp]\nhalf_period_mirror = ["varphi", "azimuth"]\n'
    )
    where = r"bad\.toml.*ocp\.half_period_mirror\[1\].*unknown state 'azimuth'"
    with pytest.raises(ProblemError, match=where):
        lk.load_problem(f)
    f.write_text('extends = "kite_surf/mirrored_steering"\n[ocp]\nhalf_period_mirror = ["bar_angle_rate"]\n')
    assert lk.load_problem(f).ocp.spec.half_period_mirror == ("bar_angle_rate",)  # a chain state
