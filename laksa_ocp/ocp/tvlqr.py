"""Time-varying LQR along an optimal periodic orbit.

The plant is the augmented system of the transcription, ``x = [y; z_free]`` (model
states and the chain states of the optimised controls), with input the decisions
``v`` (the highest control derivatives, piecewise constant in the collocation). Its
linearisation

    A(tau) = dF/dx,   B(tau) = dF/dv   at (x*(tau), v*(tau)),

comes from CasADi AD of the model's explicit ODE, evaluated exactly at
``linearisation_points`` Chebyshev-Lobatto points of every interval along the
collocation polynomials ``x*(tau)`` (no finite differences). Inside the Riccati ODE
``A`` and ``B`` are the interpolating polynomials through those points: ``x*`` is a
cubic and ``v*`` a constant on each interval, so ``A(tau)`` is smooth there and the
degree-7 interpolant is exact to ~1e-10 (checked at the interval midpoints and reported
as :attr:`PeriodicGains.interpolation_error`), while each Riccati step costs a few
matrix products instead of a full Jacobian evaluation of the model (about 20 times
faster on KiteSurf).

Periodic Riccati solution
-------------------------
The continuous periodic Riccati equation

    -dP/dtau = A'P + PA - P S P + Q,   S = B R^-1 B',   P(tau + T) = P(tau),

is solved through its Hamiltonian system: with ``[X; Y]' = H [X; Y]``,
``H = [[A, -S], [-Q, -A']]``, the ratio ``P = Y X^-1`` obeys the Riccati equation, so
between two times ``a < b``

    P(a) = (Psi21 + Psi22 P(b)) (Psi11 + Psi12 P(b))^-1,   Psi = transition of H from b to a.

The transitions do not depend on ``P``: they are computed once per substep, as matrix
exponentials of the sixth-order Magnus expansion (three Gauss points per substep, where
``A`` and ``B`` come from the interpolating polynomials), and ``P`` is carried through
them substep by substep (a transition over a whole sample interval of an orbit with
fast unstable modes is too ill-conditioned to apply at once). The substeps are doubled
until two successive refinements agree to ``rtol`` (Richardson estimate of the
sixth-order error, reported as :attr:`PeriodicGains.riccati_error`). Consecutive
substeps are multiplied into one transition while its norm stays below
:data:`TRANSITION_BOUND`. The backward sweep then costs a few small matrix products per
such block: it starts from ``P = Q`` at ``tau = T`` and repeats periods until
``P(0)`` changes by less than ``tol`` (relative) from one period to the next. For a
stabilisable and detectable periodic pair this converges to the stabilising periodic
solution; the contraction per period is about the square of the closed-loop spectral
radius, so a few periods suffice. This continuous form was chosen over a discrete
periodic Riccati on the interval grid because the feedback acts continuously
(``K(tau)`` varies within an interval), which a zero-order-hold discrete design would
not describe. (The first version integrated the Riccati ODE with CVODES interval by
interval: 31.6 s for the pumping cycle, against well under a second this way with the
linearisation compiled.)

For large, stiff orbits (the 112-state KiteElastic train: gigabytes of Hamiltonian
transitions, overflowing exponentials) ``LqrOptions(method="discrete")`` designs on the
gain sample grid from the sampled system's ``n x n`` transitions instead
(:mod:`laksa_ocp.ocp.tvlqr_discrete`); ``"auto"`` picks it by
:func:`hamiltonian_bytes`.

The gains ``K = R^-1 B' P`` are sampled at ``samples`` points per interval (both ends
included) of the last period and interpolated by a polynomial per interval.

Weights are scaled by the orbit: ``Q = diag(q / s_i**2)`` with ``s_i`` the magnitude of
state ``i`` along the orbit (grouped by physical quantity, see
:meth:`OptimalOrbit.state_scales`), ``R = diag(r / w_j**2)`` with ``w_j`` the largest
``|v*_j|``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np
import scipy.linalg

from ..native import BatchedFunction, compile_group, single_blas_thread
from .reference import OptimalOrbit, PiecewisePolynomial
from .tvlqr_discrete import (
    discrete_multipliers,
    periodic_discrete_riccati,
    polynomial_values,
    sampled_transitions,
)

#: methods of :func:`periodic_lqr`
LQR_METHODS = ("auto", "hamiltonian", "discrete")

#: bytes of the Hamiltonian method's finest level (``H`` at three Gauss points of every
#: substep) above which ``method = "auto"`` takes the discrete method
HAMILTONIAN_MEMORY_LIMIT = 2 * 1024**3


@dataclass(frozen=True)
class LqrOptions:
    """Weights and numerics of the periodic TV-LQR.

    Attributes
    ----------
    state_weight
        ``q``: overall weight of the scaled states.
    input_weight
        ``r``: overall weight of the scaled decisions. The default 1e-2 is the value of
        a scan over 1e-4...1 on the KiteSurf steering orbit that kept the closed loop
        flying under LAKSA's gusty sheared wind with a 10 % aerodynamic error (1:
        too weak, the lateral drift grows; 1e-3 and below: too aggressive, the rates
        blow up on the perturbed plant); the nominal closed-loop multipliers hardly
        change over that range.
    state_weights
        Extra factor on individual states by name (e.g. ``{"varphi": 10}``).
    state_scales, decision_scales
        Scales (dimensionless) replacing the orbit's magnitudes for the named states
        or decisions (needed where the orbit's magnitude is zero or meaningless).
    samples
        Gain samples per interval (interpolation degree ``samples - 1``), >= 2. The
        discrete method designs on the sample intervals: its ``P`` is first-order
        accurate in their length.
    linearisation_points
        Chebyshev-Lobatto points per interval where ``A``, ``B`` are evaluated exactly;
        inside the Riccati ODE they are interpolated by the polynomial through them
        (the error is reported as :attr:`PeriodicGains.interpolation_error`).
    max_periods
        Most backward periods of the Riccati sweep.
    tol
        Relative change of ``P(0)`` over one period that counts as periodic.
    rtol
        Relative accuracy of the Hamiltonian transitions (the Magnus substeps are
        doubled until their estimated error is below it). The default matches ``tol``:
        ``P`` is periodic to no better than that anyway.
    atol
        Kept for compatibility (the transitions are controlled by ``rtol`` alone).
    max_substeps
        Most Magnus substeps per gain sample interval (``method = "discrete"``: most
        Radau IIA steps per gain sample interval).
    method
        ``"hamiltonian"``: the continuous periodic Riccati solution through the
        Hamiltonian transitions (module notes); ``"discrete"``: the periodic discrete
        Riccati recursion on the gain sample grid from the sampled system's ``n x n``
        transitions (:mod:`laksa_ocp.ocp.tvlqr_discrete`; memory ``O(N samples n^2)``,
        no exponential of stiff modes); ``"auto"``: the Hamiltonian method unless its
        finest level would hold more than :data:`HAMILTONIAN_MEMORY_LIMIT` bytes.
    """

    state_weight: float = 1.0
    input_weight: float = 1e-2
    state_weights: Mapping[str, float] = field(default_factory=dict)
    state_scales: Mapping[str, float] = field(default_factory=dict)
    decision_scales: Mapping[str, float] = field(default_factory=dict)
    samples: int = 4
    linearisation_points: int = 8
    max_periods: int = 40
    tol: float = 1e-6
    rtol: float = 1e-6
    atol: float = 1e-10
    max_substeps: int = 64
    method: str = "auto"

    def __post_init__(self) -> None:
        if self.method not in LQR_METHODS:
            raise ValueError(f"method must be one of {LQR_METHODS}, not {self.method!r}")
        if self.state_weight <= 0 or self.input_weight <= 0:
            raise ValueError("state_weight and input_weight must be positive")
        if self.samples < 2 or self.linearisation_points < 2 or self.max_periods < 1 or self.tol <= 0:
            raise ValueError("need samples >= 2, linearisation_points >= 2, max_periods >= 1 and tol > 0")


@dataclass(frozen=True, eq=False)
class PeriodicGains:
    """Periodic TV-LQR gains ``K(tau)`` (``n_v x n_x``, dimensionless).

    Attributes
    ----------
    K
        The gains as a piecewise polynomial of ``tau`` (row-major entries).
    shape
        ``(n_v, n_x)``: free decisions by flown states.
    P0
        The periodic Riccati solution at ``tau = 0``.
    Q, R
        The weights used.
    periods
        Backward periods integrated.
    periodicity
        Relative change of ``P(0)`` over the last period.
    converged
        ``periodicity <= tol``.
    build_s
        Wall time of the whole computation [s].
    state_names, decision_names
        Names of the columns and rows of ``K``.
    history
        Relative change of ``P(0)`` after each period (from the second on).
    interpolation_error
        Error of the interpolated ``[A B]`` at the interval midpoints relative to its
        largest entry.
    riccati_error
        Estimated relative error of the Hamiltonian transitions.
    substeps
        Magnus substeps (discrete method: Radau IIA steps) per gain sample interval used.
    method
        The method used (``"hamiltonian"`` or ``"discrete"``).
    discrete_multipliers
        Discrete method: the sampled closed loop's multipliers, largest first (a check
        of the design; empty for the Hamiltonian method).
    options
        The weights and numerics the gains were built with.
    """

    K: PiecewisePolynomial
    shape: tuple[int, int]
    P0: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    periods: int
    periodicity: float
    converged: bool
    build_s: float
    state_names: list[str]
    decision_names: list[str]
    history: list[float] = field(default_factory=list)
    interpolation_error: float = float("nan")
    riccati_error: float = float("nan")
    substeps: int = 0
    options: LqrOptions | None = None
    method: str = "hamiltonian"
    discrete_multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def matrix(self, tau: float) -> np.ndarray:
        """``K(tau)`` (numeric)."""
        return self.K(tau).reshape(self.shape)

    def matrix_symbolic(self, tau: ca.SX) -> ca.SX:
        """``K(tau)`` as an SX matrix."""
        nv, nx = self.shape
        return ca.reshape(self.K.symbolic(tau), nx, nv).T


def linearisation(orbit: OptimalOrbit) -> ca.Function:
    """``Function(tau, x, v) -> (A, B)`` of the flown augmented system.

    ``x`` is the full augmented state, ``v`` the full decision vector; ``A`` is taken
    with respect to the flown states ``[y; z_free]`` and ``B`` with respect to the free
    decisions (the chains of fixed controls are constant).
    """
    F = orbit.explicit_dynamics()
    nx, nv = F.size1_in(1), F.size1_in(2)
    tau, x, v = ca.SX.sym("tau"), ca.SX.sym("x", nx), ca.SX.sym("v", nv)
    f = F(tau, x, v)
    idx, dec = orbit.flown_indices, orbit.free_decisions
    A = ca.jacobian(f, x)[idx, idx]
    B = ca.jacobian(f, v)[idx, dec]
    return ca.Function("linearisation", [tau, x, v], [A, B], ["tau", "x", "v"], ["A", "B"])


def lqr_weights(orbit: OptimalOrbit, options: LqrOptions) -> tuple[np.ndarray, np.ndarray]:
    """``Q`` and ``R`` scaled by the orbit's state and decision magnitudes.

    A state or decision whose magnitude along the orbit is zero (and has no scale in
    the options) gets the scale 1 (dimensionless units).
    """
    names = orbit.flown_names
    dec_names = [orbit.chains.decision_names[i] for i in orbit.free_decisions]
    s = np.where(orbit.state_scales() > 1e-12, orbit.state_scales(), 1.0)
    w = np.where(orbit.decision_scales() > 1e-12, orbit.decision_scales(), 1.0)
    for table, pool, arr, what in (
        (options.state_scales, names, s, "state_scales"),
        (options.state_weights, names, None, "state_weights"),
        (options.decision_scales, dec_names, w, "decision_scales"),
    ):
        for name in table:
            if name not in pool:
                raise KeyError(f"{what}: unknown name '{name}'; allowed: {pool}")
            if arr is not None:
                arr[pool.index(name)] = float(table[name])
    q = options.state_weight / s**2
    for name, f in options.state_weights.items():
        q[names.index(name)] *= f
    r = options.input_weight / w**2
    return np.diag(q), np.diag(r)


def chebyshev_lobatto(n: int) -> np.ndarray:
    """``n`` Chebyshev-Lobatto points on ``[0, 1]`` (both ends included)."""
    return (1 - np.cos(np.pi * np.arange(n) / (n - 1))) / 2


def _linearisation_kernel(orbit: OptimalOrbit) -> tuple[ca.Function, BatchedFunction | None]:
    """``Function(tau, x, v) -> [vec(A); vec(B)]`` (dense) and its compiled loop over
    points (``None`` when interpreted), built once per orbit."""
    cached = orbit.__dict__.get("_linearisation_kernel")
    if cached is None:
        lin = linearisation(orbit)
        tau, x, v = (ca.SX.sym(lin.name_in(i), lin.sparsity_in(i)) for i in range(3))
        A, B = lin(tau, x, v)
        flat = ca.Function("lin", [tau, x, v], [ca.densify(ca.vertcat(ca.vec(A), ca.vec(B)))])
        group = compile_group([flat], label=f"{orbit.model.name}_linearisation", batched={"lin": ()})
        cached = (flat, group.batched.get("lin"))
        orbit.__dict__["_linearisation_kernel"] = cached
    return cached


def sampled_linearisation(orbit: OptimalOrbit, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``A``, ``B`` at the local times ``points`` of every interval along the
    collocation polynomials: arrays ``(N, n, n, m)`` and ``(N, n, n_v, m)`` (one
    batched call, compiled where a C compiler is found)."""
    fn, loop = _linearisation_kernel(orbit)
    N, m = len(orbit.starts), len(points)
    points = np.asarray(points, float)
    taus = (orbit.starts[:, None] + orbit.lengths[:, None] * points[None, :]).ravel()
    C = orbit.x.coefficients  # (N, nx, q + 1)
    powers = points[:, None] ** np.arange(C.shape[2])[None, :]  # (m, q + 1)
    X = np.einsum("kiq,mq->kmi", C, powers).reshape(N * m, -1)
    V = np.repeat(orbit.nodes.V, m, axis=0)
    if loop is not None:
        flat = loop(N * m, taus, X, V)
    else:
        flat = np.asarray(fn.map(N * m)(taus, X.T, V.T)).T
    n = len(orbit.flown_indices)
    nv = len(orbit.free_decisions)
    A = flat[:, : n * n].reshape(N, m, n, n).transpose(0, 3, 2, 1)  # vec is column-major
    B = flat[:, n * n :].reshape(N, m, nv, n).transpose(0, 3, 2, 1)
    return A, B


#: Gauss-Legendre nodes on [0, 1] of the sixth-order Magnus step
_GAUSS = np.array([0.5 - np.sqrt(15) / 10, 0.5, 0.5 + np.sqrt(15) / 10])


def _commutator(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    return X @ Y - Y @ X


def _magnus_exponent(H1: np.ndarray, H2: np.ndarray, H3: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Sixth-order Magnus exponent over a step ``h`` from ``H`` at the three Gauss
    points (Blanes, Casas and Ros, BIT 40, 2000): ``Phi = expm(Omega) + O(h^7)``."""
    a1 = h * H2
    a2 = (np.sqrt(15) / 3) * h * (H3 - H1)
    a3 = (10 / 3) * h * (H3 - 2 * H2 + H1)
    c1 = _commutator(a1, a2)
    c2 = -_commutator(a1, 2 * a3 + c1) / 60
    return a1 + a3 / 12 + _commutator(-20 * a1 - a3 + c1, a2 + c2) / 240


def _hamiltonian_transitions(
    coefficients: tuple[np.ndarray, np.ndarray],
    lengths: np.ndarray,
    Q: np.ndarray,
    Rinv: np.ndarray,
    s_out: np.ndarray,
    m: int,
) -> np.ndarray:
    """Backward transitions of the Hamiltonian system over the ``m`` Magnus substeps of
    every gain sample interval: ``(N, len(s_out) - 1, m, 2n, 2n)``, entry ``[k, i, j]``
    maps ``[X; Y]`` from the end of substep ``j`` of sample interval ``i`` of interval
    ``k`` to its start."""
    Ac, Bc = coefficients
    N, n, nv = Ac.shape[0], Q.shape[0], Rinv.shape[0]
    edges = np.concatenate(
        [np.linspace(a, b, m + 1)[:-1] for a, b in zip(s_out[:-1], s_out[1:], strict=True)] + [s_out[-1:]]
    )
    widths = np.diff(edges)  # local widths of the substeps
    gauss = (edges[:-1, None] + widths[:, None] * _GAUSS[None, :]).ravel()
    A = polynomial_values(Ac, gauss, n, n)
    B = polynomial_values(Bc, gauss, n, nv)
    H = np.empty((N, len(gauss), 2 * n, 2 * n))
    H[..., :n, :n] = A
    H[..., :n, n:] = -(B @ Rinv @ B.transpose(0, 1, 3, 2))
    H[..., n:, :n] = -Q
    H[..., n:, n:] = -A.transpose(0, 1, 3, 2)
    H = H.reshape(N, len(widths), 3, 2 * n, 2 * n)
    h = lengths[:, None, None, None] * widths[None, :, None, None]  # substeps in tau
    # on a coarse level the exponential of a long substep may overflow (the re-planned
    # crosswind loops at 2 substeps): non-finite entries, which the refinement counts as
    # not converged, rather than a warning printed to every user building the gains
    with np.errstate(over="ignore", invalid="ignore"):
        E = scipy.linalg.expm(-_magnus_exponent(H[:, :, 0], H[:, :, 1], H[:, :, 2], h))  # backward
    return E.reshape(N, len(s_out) - 1, m, 2 * n, 2 * n)


#: largest norm of a product of substep transitions applied at once (a symplectic
#: transition of norm b has condition number b**2: 1e4 costs at most four digits)
TRANSITION_BOUND = 100.0


def _blocks(E: np.ndarray) -> list[list[list[np.ndarray]]]:
    """Per interval and sample interval, the substep transitions multiplied into blocks
    of norm at most :data:`TRANSITION_BOUND`, in the order they are applied (from the
    end of the sample interval back to its start)."""
    N, S, m = E.shape[:3]
    out = []
    for k in range(N):
        row = []
        for i in range(S):
            seq, cur = [], None
            for j in range(m - 1, -1, -1):
                if cur is None:
                    cur = E[k, i, j]
                    continue
                with np.errstate(over="ignore", invalid="ignore"):  # an overflowing product
                    cand = E[k, i, j] @ cur  # is split off below, not an error
                    size = np.linalg.norm(cand)
                if not size <= TRANSITION_BOUND:  # inf or nan too
                    seq.append(cur)
                    cur = E[k, i, j]
                else:
                    cur = cand
            seq.append(cur)
            row.append(seq)
        out.append(row)
    return out


def _riccati_step(Psi: np.ndarray, P: np.ndarray, n: int) -> np.ndarray:
    """``P(a) = (Psi21 + Psi22 P(b)) (Psi11 + Psi12 P(b))^-1``, symmetrised."""
    top = Psi[:n, :n] + Psi[:n, n:] @ P
    bottom = Psi[n:, :n] + Psi[n:, n:] @ P
    Pa = np.linalg.solve(top.T, bottom.T).T
    return (Pa + Pa.T) / 2


def periodic_lqr(orbit: OptimalOrbit, options: LqrOptions | None = None) -> PeriodicGains:
    """Periodic TV-LQR gains along ``orbit`` (see the module notes for the method).

    Parameters
    ----------
    orbit
        The optimal orbit.
    options
        Weights and numerics.

    Returns
    -------
    PeriodicGains
        ``converged`` is false if ``P(0)`` was not periodic to ``tol`` after
        ``max_periods`` periods (the last period's gains are still returned).
    """
    o = options or LqrOptions()
    t0 = time.perf_counter()
    with single_blas_thread():
        Q, R = lqr_weights(orbit, o)
        n = Q.shape[0]
        nv = R.shape[0]
        N = len(orbit.starts)
        pts = chebyshev_lobatto(o.linearisation_points)
        As, Bs = sampled_linearisation(orbit, pts)
        Vinv_T = np.linalg.inv(np.vander(pts, increasing=True)).T
        # monomial coefficients per interval, column-major vec of each matrix
        Ac = np.einsum("kijm,mq->kjiq", As, Vinv_T).reshape(N, n * n, -1)
        Bc = np.einsum("kijm,mq->kjiq", Bs, Vinv_T).reshape(N, n * nv, -1)
        interp_err = _interpolation_error(orbit, Ac, Bc)
        s_out = np.linspace(0.0, 1.0, o.samples)
        Rinv = np.linalg.inv(R)
        method = o.method
        if method == "auto":
            method = "hamiltonian" if hamiltonian_bytes(N, n, o) <= HAMILTONIAN_MEMORY_LIMIT else "discrete"
        if method == "discrete":
            return _discrete_gains(orbit, o, (Ac, Bc), Q, R, s_out, interp_err, t0)
        m = 2
        E = _hamiltonian_transitions((Ac, Bc), orbit.lengths, Q, Rinv, s_out, m)
        err = np.inf
        while m < o.max_substeps:
            finer = _hamiltonian_transitions((Ac, Bc), orbit.lengths, Q, Rinv, s_out, 2 * m)
            pairs = finer[:, :, 0::2] @ finer[:, :, 1::2]  # the coarse substeps, refined
            # relative change per transition, each scaled by its largest entry first (the
            # Hamiltonian transitions of an unstable orbit reach entries whose squares
            # overflow); a transition that is itself inf or nan counts as not converged
            scale = np.max(np.abs(pairs), axis=(3, 4), keepdims=True)
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                diff = np.linalg.norm((pairs - E) / scale, axis=(3, 4)) / np.linalg.norm(
                    pairs / scale, axis=(3, 4)
                )
            err = float(np.max(diff)) / 63.0  # Richardson: sixth order
            E, m = finer, 2 * m
            if err <= o.rtol:
                break
        if not np.all(np.isfinite(E)):
            raise FloatingPointError(
                f"TV-LQR: the Hamiltonian transitions overflow even with {m} Magnus substeps per "
                "gain sample interval: raise max_substeps or samples"
            )
        blocks = _blocks(E)
        P = Q.copy()
        P_prev0 = None
        change = np.inf
        history: list[float] = []
        samples = np.zeros((N, o.samples, n, n))
        periods = 0
        while periods < o.max_periods:
            periods += 1
            for k in range(N - 1, -1, -1):
                samples[k, -1] = P
                for i in range(o.samples - 2, -1, -1):
                    # block by block: a transition over a long interval of an orbit
                    # with fast modes is too ill-conditioned to apply at once
                    for Psi in blocks[k][i]:
                        P = _riccati_step(Psi, P, n)
                    samples[k, i] = P
            if P_prev0 is not None:
                change = float(np.linalg.norm(P - P_prev0) / max(np.linalg.norm(P), 1e-300))
                history.append(change)
            P_prev0 = P.copy()
            if change <= o.tol:
                break
    weights = (Q, R, o)
    figures = {"interpolation_error": interp_err, "riccati_error": err, "substeps": m}
    return _gains_record(
        orbit, (Bc, s_out, samples), weights, t0, P0=P_prev0, periods=periods, history=history, **figures
    )


def _gains_record(
    orbit: OptimalOrbit,
    riccati: tuple[np.ndarray, np.ndarray, np.ndarray],
    weights: tuple[np.ndarray, np.ndarray, LqrOptions],
    t0: float,
    **fields: Any,
) -> PeriodicGains:
    """The gains ``K = R^-1 B' P`` at the samples ``s_out`` of every interval, with
    ``riccati = (Bc, s_out, P)`` (``P`` of shape ``(N, samples, n, n)``, ``B`` from its
    interpolant ``Bc``), fitted along the orbit; their record with the build time since
    ``t0``, the periodicity (the last change of ``P(0)`` in ``fields["history"]``) and the
    method's own ``fields``."""
    Bc, s_out, P = riccati
    Q, R, o = weights
    N, n, nv = P.shape[0], Q.shape[0], R.shape[0]
    Bsamp = polynomial_values(Bc, s_out, n, nv)  # (N, samples, n, nv)
    Ks = np.einsum("ab,kmcb,kmcj->kajm", np.linalg.inv(R), Bsamp, P)  # (N, nv, n, samples)
    Kpp = PiecewisePolynomial.fit(orbit.starts, orbit.lengths, orbit.period, s_out, Ks.reshape(N, nv * n, -1))
    history = fields["history"]
    periodicity = history[-1] if history else float("inf")
    return PeriodicGains(
        K=Kpp,
        shape=(nv, n),
        Q=Q,
        R=R,
        periodicity=periodicity,
        converged=periodicity <= o.tol,
        build_s=time.perf_counter() - t0,
        state_names=orbit.flown_names,
        decision_names=[orbit.chains.decision_names[i] for i in orbit.free_decisions],
        options=o,
        **fields,
    )


def hamiltonian_bytes(intervals: int, states: int, options: LqrOptions) -> int:
    """Bytes of the Hamiltonian method's finest level: ``H`` at the three Gauss points of
    each of ``max_substeps`` substeps of every gain sample interval (``2n x 2n``
    doubles; the exponentials and the previous level add about as much again)."""
    per = (options.samples - 1) * options.max_substeps * 3 * (2 * states) ** 2 * 8
    return int(intervals * per)


def _discrete_gains(
    orbit: OptimalOrbit,
    o: LqrOptions,
    coefficients: tuple[np.ndarray, np.ndarray],
    Q: np.ndarray,
    R: np.ndarray,
    s_out: np.ndarray,
    interp_err: float,
    t0: float,
) -> PeriodicGains:
    """The gains by the discrete method (:mod:`laksa_ocp.ocp.tvlqr_discrete`)."""
    Ac, Bc = coefficients
    Phi, Gamma, err, m = sampled_transitions(Ac, Bc, orbit.lengths, s_out, o.rtol, o.max_substeps)
    widths = orbit.lengths[:, None] * np.diff(s_out)[None, :]
    P, Kd, history, periods = periodic_discrete_riccati(Phi, Gamma, widths, Q, R, o.tol, o.max_periods)
    figures = {"interpolation_error": interp_err, "riccati_error": err, "substeps": m}
    multipliers = discrete_multipliers(Phi, Gamma, Kd)
    return _gains_record(
        orbit,
        (Bc, s_out, P),
        (Q, R, o),
        t0,
        P0=P[0, 0],
        periods=periods,
        history=history,
        method="discrete",
        discrete_multipliers=multipliers,
        **figures,
    )


def _interpolation_error(orbit: OptimalOrbit, Ac: np.ndarray, Bc: np.ndarray) -> float:
    """Largest error of the interpolated ``[A B]`` at the interval midpoints, relative
    to the largest entry of the exact one there."""
    mid = np.array([0.5])
    A, B = sampled_linearisation(orbit, mid)
    powers = 0.5 ** np.arange(Ac.shape[2])
    N, n = A.shape[0], A.shape[1]
    Ai = (Ac @ powers).reshape(N, n, n).transpose(0, 2, 1)
    Bi = (Bc @ powers).reshape(N, -1, n).transpose(0, 2, 1)
    err = max(np.max(np.abs(Ai - A[..., 0])), np.max(np.abs(Bi - B[..., 0])))
    scale = max(np.max(np.abs(A)), np.max(np.abs(B)))
    return float(err / scale)


# -- saved with the law ---------------------------------------------------------------------

#: file of the gains in a solution folder
GAINS_FILE = "gains.npz"
GAINS_FORMAT = "laksa-ocp periodic TV-LQR gains"


def orbit_fingerprint(orbit: OptimalOrbit) -> str:
    """Hash of what the gains depend on: the model, its parameters, the grid, the
    orbit's nodes and decisions, the flown states and free decisions."""
    h = hashlib.sha256()
    h.update(json.dumps([orbit.model.name, orbit.flown_names, list(orbit.free_decisions)]).encode())
    for a in (orbit.p, orbit.fractions, orbit.nodes.X, orbit.nodes.XN, orbit.nodes.V, [orbit.period]):
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    return h.hexdigest()


def _options_record(o: LqrOptions) -> dict[str, Any]:
    rec = dataclasses.asdict(o)
    for k, v in rec.items():
        if isinstance(v, Mapping):
            rec[k] = {str(n): float(x) for n, x in sorted(v.items())}
    return rec


def save_gains(gains: PeriodicGains, orbit: OptimalOrbit, folder: str | Path) -> Path:
    """Write ``gains`` to ``folder/gains.npz`` (arrays and a JSON record, no pickle),
    tagged with the orbit's fingerprint and the options; written to a temporary file
    and renamed, so a reader never sees half a file. Returns the path."""
    folder = Path(folder)
    meta = {
        "format": GAINS_FORMAT,
        "orbit": orbit_fingerprint(orbit),
        "options": None if gains.options is None else _options_record(gains.options),
        "shape": list(gains.shape),
        "periods": gains.periods,
        "periodicity": gains.periodicity,
        "converged": gains.converged,
        "build_s": gains.build_s,
        "state_names": list(gains.state_names),
        "decision_names": list(gains.decision_names),
        "history": list(gains.history),
        "interpolation_error": gains.interpolation_error,
        "riccati_error": gains.riccati_error,
        "substeps": gains.substeps,
        "method": gains.method,
        "period": gains.K.period,
    }
    target = folder / GAINS_FILE
    fd, tmp = tempfile.mkstemp(prefix=".gains.", suffix=".npz", dir=folder)
    os.close(fd)
    try:
        np.savez(
            tmp,
            starts=gains.K.starts,
            lengths=gains.K.lengths,
            coefficients=gains.K.coefficients,
            P0=gains.P0,
            Q=gains.Q,
            R=gains.R,
            discrete_multipliers=np.asarray(gains.discrete_multipliers, complex),
            metadata=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8),
        )
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return target


def load_gains(
    folder: str | Path, orbit: OptimalOrbit, options: LqrOptions | None = None
) -> PeriodicGains | None:
    """The gains saved in ``folder`` if they were built for this ``orbit`` with these
    ``options`` (default options if ``None``); ``None`` when there are none, they are
    for another orbit or other options, or the file is not a gains file."""
    path = Path(folder) / GAINS_FILE
    if not path.exists():
        return None
    o = options or LqrOptions()
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(bytes(z["metadata"]).decode())
            arrays = {k: np.asarray(z[k]) for k in ("starts", "lengths", "coefficients", "P0", "Q", "R")}
            multipliers = (
                np.asarray(z["discrete_multipliers"]) if "discrete_multipliers" in z else np.zeros(0)
            )
    except (OSError, KeyError, ValueError):
        return None
    if meta.get("format") != GAINS_FORMAT or meta.get("orbit") != orbit_fingerprint(orbit):
        return None
    if meta.get("options") != _options_record(o):
        return None
    K = PiecewisePolynomial(
        arrays["starts"], arrays["lengths"], float(meta["period"]), arrays["coefficients"]
    )
    return PeriodicGains(
        K=K,
        shape=tuple(meta["shape"]),
        P0=arrays["P0"],
        Q=arrays["Q"],
        R=arrays["R"],
        periods=int(meta["periods"]),
        periodicity=float(meta["periodicity"]),
        converged=bool(meta["converged"]),
        build_s=float(meta["build_s"]),
        state_names=list(meta["state_names"]),
        decision_names=list(meta["decision_names"]),
        history=[float(v) for v in meta["history"]],
        interpolation_error=float(meta["interpolation_error"]),
        riccati_error=float(meta["riccati_error"]),
        substeps=int(meta["substeps"]),
        options=o,
        method=str(meta.get("method", "hamiltonian")),
        discrete_multipliers=multipliers,
    )


def gains_for_folder(
    folder: str | Path, orbit: OptimalOrbit, options: LqrOptions | None = None
) -> tuple[PeriodicGains, bool]:
    """The gains of the law saved in ``folder``: loaded from its ``gains.npz`` when
    they match the orbit and options, else built and saved there.

    Returns
    -------
    tuple
        The gains and whether they were loaded (``False``: built now).
    """
    loaded = load_gains(folder, orbit, options)
    if loaded is not None:
        return loaded, True
    gains = periodic_lqr(orbit, options)
    try:
        save_gains(gains, orbit, folder)
    except OSError:
        pass  # a read-only folder: the gains are used, not kept
    return gains, False
