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

    -dP/dtau = A'P + PA - P B R^-1 B' P + Q,   P(tau + T) = P(tau),

is integrated backwards in time, interval by interval (the right-hand side jumps with
``v*`` at the interval boundaries, so CVODES restarts there), starting from ``P = Q`` at
``tau = T`` and repeating periods until ``P(0)`` changes by less than ``tol`` (relative)
from one period to the next. For a stabilisable and detectable periodic pair this
backward sweep converges to the stabilising periodic solution; the contraction per
period is about the square of the closed-loop spectral radius, so a few periods
suffice. This continuous form was chosen over a discrete periodic Riccati on the
interval grid because the feedback acts continuously (``K(tau)`` varies within an
interval), which a zero-order-hold discrete design would not describe.

The gains ``K = R^-1 B' P`` are sampled at ``samples`` points per interval (both ends
included) of the last period and interpolated by a polynomial per interval.

Weights are scaled by the orbit: ``Q = diag(q / s_i**2)`` with ``s_i`` the magnitude of
state ``i`` along the orbit (grouped by physical quantity, see
:meth:`OptimalOrbit.state_scales`), ``R = diag(r / w_j**2)`` with ``w_j`` the largest
``|v*_j|``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .reference import OptimalOrbit, PiecewisePolynomial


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
        Gain samples per interval (interpolation degree ``samples - 1``), >= 2.
    linearisation_points
        Chebyshev-Lobatto points per interval where ``A``, ``B`` are evaluated exactly;
        inside the Riccati ODE they are interpolated by the polynomial through them
        (the error is reported as :attr:`PeriodicGains.interpolation_error`).
    max_periods
        Most backward periods of the Riccati sweep.
    tol
        Relative change of ``P(0)`` over one period that counts as periodic.
    rtol, atol
        CVODES tolerances of the Riccati integration.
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
    rtol: float = 1e-8
    atol: float = 1e-10

    def __post_init__(self) -> None:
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


def sampled_linearisation(orbit: OptimalOrbit, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact ``A``, ``B`` at the local times ``points`` of every interval along the
    collocation polynomials: arrays ``(N, n, n, m)`` and ``(N, n, n_v, m)``."""
    lin = linearisation(orbit)
    N, m = len(orbit.starts), len(points)
    taus = (orbit.starts[:, None] + orbit.lengths[:, None] * np.asarray(points)[None, :]).ravel()
    k_of = np.repeat(np.arange(N), m)
    X = np.array(
        [
            orbit.x.coefficients[k] @ s ** np.arange(orbit.x.coefficients.shape[2])
            for k, s in zip(k_of, np.tile(points, N), strict=True)
        ]
    )
    V = orbit.nodes.V[k_of]
    A, B = lin.map(N * m)(taus, X.T, V.T)
    n, nv = lin.size1_out(0), lin.size2_out(1)
    A = np.asarray(A).reshape(n, N * m, n).transpose(1, 0, 2)
    B = np.asarray(B).reshape(n, N * m, nv).transpose(1, 0, 2)
    return (
        A.reshape(N, m, n, n).transpose(0, 2, 3, 1),
        B.reshape(N, m, n, nv).transpose(0, 2, 3, 1),
    )


def _riccati_integrator(
    n: int, nv: int, q1: int, Q: np.ndarray, R: np.ndarray, s_out: np.ndarray, options: LqrOptions
) -> ca.Function:
    """CVODES integrator of the Riccati ODE backwards over one interval.

    Integration variable ``sigma = 1 - s`` in ``[0, 1]``; parameters
    ``[h_k, vec(A coefficients), vec(B coefficients)]`` (monomial coefficients in ``s``,
    ``q1`` per entry); outputs at the ``sigma`` values of ``s_out``.
    """
    sigma = ca.SX.sym("sigma")
    P = ca.SX.sym("P", n * n)
    h_k = ca.SX.sym("h_k")
    Ac = ca.SX.sym("Ac", n * n, q1)
    Bc = ca.SX.sym("Bc", n * nv, q1)
    s = 1 - sigma

    def horner(C: ca.SX) -> ca.SX:
        out = C[:, q1 - 1]
        for j in range(q1 - 2, -1, -1):
            out = out * s + C[:, j]
        return out

    A = ca.reshape(horner(Ac), n, n)
    B = ca.reshape(horner(Bc), n, nv)
    Pm = ca.reshape(P, n, n)
    PB = ca.mtimes(Pm, B)
    rhs = ca.mtimes(A.T, Pm) + ca.mtimes(Pm, A) - ca.mtimes(ca.mtimes(PB, ca.DM(np.linalg.inv(R))), PB.T)
    rhs = rhs + ca.DM(Q)
    par = ca.vertcat(h_k, ca.vec(Ac), ca.vec(Bc))
    dae = {"x": P, "t": sigma, "p": par, "ode": h_k * ca.vec(rhs)}
    opts = {
        "abstol": options.atol,
        "reltol": options.rtol,
        "max_num_steps": 200_000,
        "linear_solver": "csparse",
    }
    grid = sorted(set(np.round(1.0 - np.asarray(s_out, float), 14)) - {0.0})
    return ca.integrator("riccati", "cvodes", dae, 0.0, grid, opts)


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
    F = _riccati_integrator(n, nv, len(pts), Q, R, s_out, o)
    Rinv = np.linalg.inv(R)
    P = Q.copy()
    P_prev0 = None
    change = np.inf
    history: list[float] = []
    samples = np.zeros((N, o.samples, n, n))
    periods = 0
    while periods < o.max_periods:
        periods += 1
        for k in range(N - 1, -1, -1):
            par = np.concatenate([[orbit.lengths[k]], Ac[k].T.ravel(), Bc[k].T.ravel()])
            res = np.asarray(F(x0=P.T.ravel(), p=par)["xf"])  # columns: sigma increasing
            Ps = [P] + [res[:, i].reshape(n, n).T for i in range(res.shape[1])]
            for i, M in enumerate(Ps):  # Ps[i] is at s = s_out[-1 - i]
                samples[k, o.samples - 1 - i] = (M + M.T) / 2
            P = samples[k, 0]
        if P_prev0 is not None:
            change = float(np.linalg.norm(P - P_prev0) / max(np.linalg.norm(P), 1e-300))
            history.append(change)
        P_prev0 = P.copy()
        if change <= o.tol:
            break
    # gains K = R^-1 B' P at the samples (B exact there)
    _, Bsamp = sampled_linearisation(orbit, s_out)
    Ks = np.einsum("ba,kiam,kmij->kbjm", Rinv, Bsamp, samples)  # (N, nv, n, samples)
    Kpp = PiecewisePolynomial.fit(orbit.starts, orbit.lengths, orbit.period, s_out, Ks.reshape(N, nv * n, -1))
    dec_names = [orbit.chains.decision_names[i] for i in orbit.free_decisions]
    return PeriodicGains(
        K=Kpp,
        shape=(nv, n),
        P0=P_prev0,
        Q=Q,
        R=R,
        periods=periods,
        periodicity=change,
        converged=change <= o.tol,
        build_s=time.perf_counter() - t0,
        state_names=orbit.flown_names,
        decision_names=dec_names,
        history=history,
        interpolation_error=interp_err,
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
