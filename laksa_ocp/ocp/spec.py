"""Typed, frozen descriptions of an optimal-control problem.

All user-facing values are SI (seconds, radians, metres, newtons, watts); the
transcription converts them with the model's reference scales.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..checks import MAX_DEGREE, MAX_INTERVALS, MAX_REFINE_PASSES
from ..options import check, option

SCHEMES = ("radau", "legendre")
#: forms of the dynamics a transcription can collocate (see :attr:`OcpSpec.dynamics`)
DYNAMICS_FORMS = ("implicit", "explicit")


@dataclass(frozen=True)
class Collocation:
    """Direct collocation settings.

    Attributes
    ----------
    intervals
        Number of intervals ``N``.
    degree
        Collocation points per interval ``d``.
    scheme
        ``"radau"`` (order 2d-1, stiffly accurate) or ``"legendre"`` (Gauss, order 2d).
    grid
        Optional interval lengths as fractions of the horizon (``N`` positive numbers,
        normalised to sum 1); uniform when ``None``.
    control_index
        Optional control interval of each collocation interval (``N`` integers from 0,
        non-decreasing by steps of 0 or 1): consecutive intervals with the same index
        share one set of decisions, so the decisions are piecewise constant on a coarser
        grid than the states (mesh refinement that keeps the control parametrisation,
        see :mod:`laksa_ocp.ocp.refine`). ``None``: one set per interval.
    """

    intervals: int = option(40, minimum=1, maximum=MAX_INTERVALS)
    degree: int = option(3, minimum=1, maximum=MAX_DEGREE)
    scheme: str = option("radau", choices=SCHEMES)
    grid: tuple[float, ...] | None = option(None, read=False)
    control_index: tuple[int, ...] | None = option(None, read=False)

    def __post_init__(self) -> None:
        check(self)
        if self.grid is not None and (len(self.grid) != self.intervals or min(self.grid) <= 0):
            raise ValueError("grid must have one positive fraction per interval")
        if self.control_index is not None:
            c = np.asarray(self.control_index)
            steps = np.diff(c)
            if len(c) != self.intervals or c[0] != 0 or np.any((steps != 0) & (steps != 1)):
                raise ValueError(
                    "control_index must give each interval its control interval: "
                    "N integers from 0, non-decreasing by steps of 0 or 1"
                )

    def controls(self) -> np.ndarray:
        """Control interval of each collocation interval, shape ``(N,)``."""
        if self.control_index is None:
            return np.arange(self.intervals)
        return np.asarray(self.control_index, dtype=int)

    def fractions(self) -> list[float]:
        """Interval lengths as fractions of the horizon."""
        if self.grid is None:
            return [1.0 / self.intervals] * self.intervals
        s = sum(self.grid)
        return [g / s for g in self.grid]


@dataclass(frozen=True)
class Horizon:
    """Fixed or free horizon (seconds).

    ``fixed`` set: the horizon is that; otherwise it is a decision variable in
    ``[lower, upper]`` started at ``guess``.
    """

    fixed: float | None = None
    lower: float = 0.0
    upper: float = math.inf
    guess: float | None = None

    def __post_init__(self) -> None:
        if self.fixed is not None and self.fixed <= 0:
            raise ValueError("fixed horizon must be positive")
        if self.fixed is None and not (0 <= self.lower < self.upper):
            raise ValueError("need 0 <= lower < upper for a free horizon")


@dataclass(frozen=True)
class Bound:
    """Bounds on a state, control (any level of a rate chain) or model output, in SI.

    ``component`` selects one component of a vector output.
    """

    name: str
    lower: float = -math.inf
    upper: float = math.inf
    component: int | None = None

    def __post_init__(self) -> None:
        if self.lower > self.upper:
            raise ValueError(f"bound on '{self.name}': lower > upper")


@dataclass(frozen=True)
class Waypoint:
    """A state held within ``[lower, upper]`` (SI) at a fraction of the horizon.

    The constraint applies at the interval boundary nearest ``fraction * horizon``
    (e.g. the azimuth at half period for a figure of eight).
    """

    fraction: float
    name: str
    lower: float
    upper: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.fraction <= 1.0:
            raise ValueError(f"waypoint on '{self.name}': fraction must be in [0, 1], got {self.fraction}")
        if self.lower > self.upper:
            raise ValueError(f"waypoint on '{self.name}': lower > upper")


@dataclass(frozen=True)
class Term:
    """One named objective term (see :mod:`laksa_ocp.ocp.terms`).

    ``sense`` ``"max"`` maximises the term (it enters the cost with a minus sign).
    """

    kind: str
    weight: float = 1.0
    sense: str = "min"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.sense not in ("min", "max"):
            raise ValueError("sense must be 'min' or 'max'")


#: MUMPS orderings by name -> IPOPT's ``mumps_pivot_order`` (ICNTL(7))
#: starts of a refinement pass (:attr:`Refinement.guess`)
REFINED_GUESSES = ("polynomials", "intervals", "horizon")

MUMPS_ORDERINGS: dict[str, int] = {
    "amd": 0,
    "amf": 2,
    "scotch": 3,
    "pord": 4,
    "metis": 5,
    "qamd": 6,
    "auto": 7,
}


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings (MUMPS by default; ``"ma27"``/``"ma57"`` if HSL is installed).

    Attributes
    ----------
    linear_solver
        IPOPT's linear solver.
    max_iter
        Maximum IPOPT iterations per solve.
    tol, acceptable_tol
        IPOPT's convergence and acceptable tolerances.
    print_level
        IPOPT verbosity (0 silent, 5 per iteration).
    mu_strategy
        Barrier update: ``"adaptive"`` or IPOPT's default ``"monotone"``.
    extra
        Any other IPOPT option by its own name (``[ocp.solver.ipopt]``).
    threads
        Threads evaluating the interval-wise Hessian and Jacobian blocks.
    compile
        Compile the per-point Hessian and Jacobian kernels to C (cached on disk, see
        :mod:`laksa_ocp.ocp.native`); pays off on large models.
    blas_threads
        Threads of the BLAS under MUMPS (``0``: the library's default, all cores).
    ordering
        MUMPS fill-reducing ordering (one of :data:`MUMPS_ORDERINGS`); METIS keeps the
        fill-in of the periodic, free-horizon KKT systems low (traction: 212 iterations
        against more than 1000 with MUMPS' automatic choice on one BLAS thread).
    """

    linear_solver: str = "mumps"
    max_iter: int = option(1000, minimum=1)
    tol: float = option(1e-8, minimum=0.0, positive=True)
    acceptable_tol: float = option(1e-6, minimum=0.0, positive=True)
    print_level: int = option(0, minimum=0, maximum=12)
    mu_strategy: str = option("adaptive", choices=("adaptive", "monotone"))
    extra: Mapping[str, str | int | float] = option(key="ipopt", default_factory=dict)
    threads: int = option(1, minimum=1)
    compile: bool = False
    blas_threads: int = option(1, minimum=0)
    ordering: str = option("metis", choices=tuple(MUMPS_ORDERINGS))

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class Homotopy:
    """Continuation from the initial guess to the problem.

    Stage ``s`` minimises ``s * J + (1 - s) * tracking_weight * |X - X_guess|^2`` over
    the state nodes, subject to the dynamics and every constraint, each stage started
    from the previous one. ``stages = (0.0, 1.0)`` first makes the guess a consistent
    (periodic) trajectory near itself and then optimises; ``()`` solves directly.

    Attributes
    ----------
    stages
        The values of ``s``, the last one 1 (the problem itself).
    tracking_weight
        Weight of the squared deviation from the guess.
    release_horizon
        Hold a free horizon at its guess through the stages, then free it in a last stage.
    warm_start
        Start every stage after the first from the previous one's multipliers, with a
        small barrier parameter (IPOPT warm start) instead of re-centring.
    coarse_intervals
        Run the stages on this many uniform intervals (a divisor of the grid's), then
        split every interval evenly and solve the declared grid once more, warm-started
        from the mapped solution and multipliers (see :mod:`laksa_ocp.ocp.refine`); not
        used when it does not divide the grid (an ``intervals`` override) or the grid is
        non-uniform.
    coarse_degree
        With ``coarse_intervals``: the collocation degree of the coarse grid and of its
        split onto the declared intervals; the declared degree is then solved once more
        on the declared intervals, warm-started from that solution (the same decisions,
        cheaper iterations on the way; ``None``: the declared degree throughout).
    """

    stages: tuple[float, ...] = option((), minimum=0.0, maximum=1.0)
    tracking_weight: float = option(1.0, minimum=0.0)
    release_horizon: bool = False
    warm_start: bool = False
    coarse_intervals: int | None = option(None, minimum=1)
    coarse_degree: int | None = option(None, minimum=1, maximum=MAX_DEGREE)

    def __post_init__(self) -> None:
        check(self)
        if self.stages and self.stages[-1] != 1.0:
            raise ValueError("stages: the last homotopy stage must be 1 (the problem itself)")


@dataclass(frozen=True)
class Refinement:
    """Mesh refinement after the solve (see :mod:`laksa_ocp.ocp.refine`).

    Each pass re-integrates every interval from its node with CVODES; intervals whose
    relative mismatch exceeds ``tolerance`` are split into equal parts (at most
    ``max_split``) and the problem is solved again from the previous solution and its
    multipliers.

    Attributes
    ----------
    passes
        Refinement passes (0: solve on the declared grid alone).
    tolerance
        Relative re-simulation mismatch an interval may have.
    max_split
        Most parts an interval is split into per pass.
    max_intervals
        The grid is not refined beyond this many intervals.
    hold_controls
        The split intervals keep sharing their parent's decisions, so only the state
        grid is refined and the control parametrisation (hence the problem being
        approximated) stays the declared one; otherwise every new interval has its own
        decisions.
    split_target
        Count the parts to bring the mismatch to this fraction of the tolerance (below 1
        where the assumed ``h^2`` decay is optimistic, so that one pass is enough
        instead of several).
    guess
        Start of each pass: ``"polynomials"`` (the previous collocation polynomials at
        the new nodes), ``"intervals"`` (each previous interval integrated from its node
        with its decisions) or ``"horizon"`` (the whole horizon integrated from the first
        node), see :func:`~laksa_ocp.ocp.refine.integrated_guess`.
    """

    passes: int = option(0, minimum=0, maximum=MAX_REFINE_PASSES)
    tolerance: float = option(1e-4, minimum=0.0, positive=True)
    max_split: int = option(4, minimum=2)
    max_intervals: int = option(1000, minimum=1)
    hold_controls: bool = False
    split_target: float = option(1.0, minimum=0.0, maximum=1.0, positive=True)
    guess: str = option("polynomials", choices=REFINED_GUESSES)

    def __post_init__(self) -> None:
        check(self)


@dataclass(frozen=True)
class OcpSpec:
    """An optimal-control problem on a model.

    Attributes
    ----------
    horizon
        Fixed or free horizon.
    periodic
        Periodic boundary conditions on every state (model states and control chains).
    phase_fix
        For free-period periodic orbits: ``(state name, value in SI)`` fixed at t = 0.
    initial, final
        Two-point boundary values ``{state name: SI value}`` (for non-periodic problems
        or in addition to periodicity).
    bounds
        Bounds on states, controls and outputs.
    waypoints
        States constrained at given fractions of the horizon.
    objective
        Terms summed into the cost (each scaled by its weight).
    free_controls
        Base controls that are optimised; the others are held at ``fixed_controls`` or
        the nominal value with zero rates.
    fixed_controls
        SI values of the controls that are not optimised.
    collocation, solver
        Numerical settings.
    homotopy
        Continuation from the guess (see :class:`Homotopy`).
    refinement
        Mesh refinement by re-simulation after the solve (see :class:`Refinement`).
    extra_derivatives
        Extra derivative levels of every control chain (see
        :mod:`laksa_ocp.ocp.chains`): 1 makes the model's highest control rate
        continuous, its derivative the decision.
    windings
        Whole turns of angle states over the horizon (``{"psi": 1}``): periodicity then
        reads ``x(T) = x(0) + 2 pi n`` for those states (a loop turns the heading once).
    half_period_mirror
        States whose sign flips after half a period (``()``: no such constraint). When
        given, ``x(T/2) = S x(0)`` with ``S = -1`` on these states and ``+1`` on every
        other: the second half of the orbit is the mirror image of the first (a
        figure-eight symmetric about the wind's vertical plane: azimuth, lateral angles,
        their rates and the steering control change sign, the rest repeats). The node
        at ``T/2`` must be an interval boundary (an even number of intervals).
    scale_residuals
        Divide each implicit collocation residual row by its largest mass-matrix entry
        at the model's default state (constant factors: the solution is unchanged,
        IPOPT's measure of infeasibility is balanced across rows of very different
        inertia).
    dynamics
        Form of the dynamics collocated: ``"implicit"`` (default) ``E(y) ydot = f``, no
        mass matrix inverted; ``"explicit"`` the model's ODE ``ydot = f(y)``, for models
        whose mass matrix is ill-conditioned (KiteAcrobat: cond(M) ~ 4e4), where the
        unevenly scaled implicit residuals make IPOPT leave the feasible region.
    """

    horizon: Horizon = option(read=False)
    objective: tuple[Term, ...] = option(read=False)
    periodic: bool = True
    phase_fix: tuple[str, float] | None = option(None, read=False)
    initial: Mapping[str, float] = option(read=False, default_factory=dict)
    final: Mapping[str, float] = option(read=False, default_factory=dict)
    bounds: tuple[Bound, ...] = option((), read=False)
    waypoints: tuple[Waypoint, ...] = option((), read=False)
    free_controls: tuple[str, ...] = option((), read=False)
    fixed_controls: Mapping[str, float] = option(read=False, default_factory=dict)
    collocation: Collocation = option(read=False, default_factory=Collocation)
    solver: SolverOptions = option(read=False, default_factory=SolverOptions)
    homotopy: Homotopy = option(read=False, default_factory=Homotopy)
    refinement: Refinement = option(read=False, default_factory=Refinement)
    extra_derivatives: int = option(0, minimum=0)
    dynamics: str = option("implicit", choices=DYNAMICS_FORMS)
    windings: Mapping[str, int] = option(read=False, default_factory=dict)
    half_period_mirror: tuple[str, ...] = option((), read=False)
    scale_residuals: bool = False

    def __post_init__(self) -> None:
        check(self)
