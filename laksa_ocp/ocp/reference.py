"""The optimal periodic orbit as functions of time, numeric and symbolic.

An optimal-control solution is a piecewise polynomial: on interval ``k`` (start
``t_k``, length ``h_k``) the augmented state is the collocation polynomial through the
interval's nodes and the decisions are constant. :class:`PiecewisePolynomial` holds
such a function in monomial form in the local time ``s = (tau - t_k)/h_k`` and evaluates
it at any ``tau`` (taken modulo the period) with NumPy or as a CasADi SX expression, so
a control law can replay the orbit inside a closed-loop right-hand side.
:class:`OptimalOrbit` gathers what the flying layer needs: the model and parameters the
solution was computed with, the control chains, the grid, ``x*(tau)`` and ``v*(tau)``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from ..exceptions import ResultFileError
from ..model import Model
from .chains import ControlChains
from .collocation import Guess
from .protocols import SavedProblem
from .scheme import CollocationScheme, collocation_scheme
from .solve import OcpSolution, SavedSolution
from .spec import Term

if TYPE_CHECKING:
    from ..problems import Problem


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """A periodic, vector-valued piecewise polynomial of dimensionless time.

    Attributes
    ----------
    starts
        Interval starts ``t_k`` in ``[0, period)``, increasing, ``starts[0] = 0``.
    lengths
        Interval lengths ``h_k`` (they sum to ``period``).
    period
        Period ``T``; the function is evaluated at ``tau mod T``.
    coefficients
        Shape ``(N, m, q + 1)``: on interval ``k`` the value is
        ``sum_j coefficients[k, :, j] * s**j`` with ``s = (tau - t_k) / h_k``.
    offsets
        Increase of each component per period (``2 pi`` for an angle that winds once),
        added ``floor(tau / T)`` times; ``None``: strictly periodic.
    """

    starts: np.ndarray
    lengths: np.ndarray
    period: float
    coefficients: np.ndarray
    offsets: np.ndarray | None = None

    @classmethod
    def fit(
        cls, starts: np.ndarray, lengths: np.ndarray, period: float, s_points: np.ndarray, values: np.ndarray
    ) -> PiecewisePolynomial:
        """Interpolate ``values`` (shape ``(N, m, len(s_points))``) given at the local
        times ``s_points`` of every interval by a polynomial of degree
        ``len(s_points) - 1`` per interval."""
        s_points = np.asarray(s_points, float)
        V = np.vander(s_points, increasing=True)  # V[i, j] = s_i**j
        coeffs = np.asarray(values, float) @ np.linalg.inv(V).T
        return cls(np.asarray(starts, float), np.asarray(lengths, float), float(period), coeffs)

    @property
    def size(self) -> int:
        """Number of components ``m``."""
        return int(self.coefficients.shape[1])

    def locate(self, tau: float) -> tuple[int, float]:
        """Interval index and local time ``s`` of ``tau`` (modulo the period)."""
        tm = float(tau) - self.period * np.floor(float(tau) / self.period)
        k = int(np.clip(np.searchsorted(self.starts, tm, side="right") - 1, 0, len(self.starts) - 1))
        return k, (tm - self.starts[k]) / self.lengths[k]

    def __call__(self, tau: float) -> np.ndarray:
        """Numeric value at ``tau``, shape ``(m,)``."""
        k, s = self.locate(tau)
        value = self.coefficients[k] @ s ** np.arange(self.coefficients.shape[2])
        if self.offsets is not None:
            value = value + np.floor(float(tau) / self.period) * self.offsets
        return value

    def values(self, taus: np.ndarray) -> np.ndarray:
        """Numeric values at many times at once, shape ``(len(taus), m)``."""
        taus = np.asarray(taus, float).ravel()
        n = np.floor(taus / self.period)
        tm = taus - self.period * n
        k = np.clip(np.searchsorted(self.starts, tm, side="right") - 1, 0, len(self.starts) - 1)
        s = (tm - self.starts[k]) / self.lengths[k]
        powers = s[:, None] ** np.arange(self.coefficients.shape[2])[None, :]
        out = np.einsum("tmq,tq->tm", self.coefficients[k], powers)
        if self.offsets is not None:
            out = out + n[:, None] * np.asarray(self.offsets, float)[None, :]
        return out

    def symbolic(self, tau: ca.SX) -> ca.SX:
        """SX expression of the value at the symbolic time ``tau`` (an ``(m, 1)`` column).

        The interval is selected by a one-hot vector of step functions of
        ``tau mod T``; the integrator is restarted at the interval boundaries
        (see :meth:`boundaries`), so the steps are never crossed inside a step.
        """
        N, m, q1 = self.coefficients.shape
        tm = tau - self.period * ca.floor(tau / self.period)
        steps = [ca.SX(1.0)] + [tm >= float(t) for t in self.starts[1:]] + [ca.SX(0.0)]
        onehot = ca.vertcat(*[steps[k] - steps[k + 1] for k in range(N)])
        start = ca.dot(ca.DM(self.starts), onehot)
        length = ca.dot(ca.DM(self.lengths), onehot)
        s = (tm - start) / length
        # (m * (q + 1), N) table of coefficients, selected by the one-hot vector
        table = ca.DM(self.coefficients.transpose(1, 2, 0).reshape(m * q1, N))
        c = ca.reshape(ca.mtimes(table, onehot), q1, m).T if m else ca.SX(0, 1)
        value = c[:, q1 - 1]
        for j in range(q1 - 2, -1, -1):
            value = value * s + c[:, j]
        if self.offsets is not None:
            value = value + ca.floor(tau / self.period) * ca.DM(self.offsets)
        return value

    def boundaries(self, tau0: float, tau1: float) -> list[float]:
        """Interval boundaries ``n T + t_k`` strictly inside ``(tau0, tau1)``."""
        out = []
        n0, n1 = int(np.floor(tau0 / self.period)) - 1, int(np.ceil(tau1 / self.period)) + 1
        eps = 1e-12 * max(1.0, abs(tau1))
        for n in range(n0, n1 + 1):
            for t in self.starts:
                b = n * self.period + float(t)
                if tau0 + eps < b < tau1 - eps:
                    out.append(b)
        return sorted(out)


def monomial_table(scheme: CollocationScheme) -> np.ndarray:
    """``L[r, j]``: coefficient of ``s**j`` in the ``r``-th Lagrange basis polynomial."""
    return np.linalg.inv(np.vander(scheme.points, increasing=True)).T


@dataclass(frozen=True, eq=False)
class OptimalOrbit:
    """An optimal periodic orbit, ready to be flown.

    Attributes
    ----------
    model
        The model the solution was computed with (the controller's model).
    p
        Its parameter vector (SI).
    chains
        The control chains of the transcription (augmented state ``x = [y; z]``).
    free_controls
        Base controls that were optimised; the chains of the others are constant.
    scheme
        The collocation scheme.
    fractions
        Interval lengths as fractions of the period.
    nodes
        The node values of the solution.
    objective_term
        The first objective term of the problem (for comparisons), if known.
    objective
        Its value at the optimum (SI), if known.
    problem
        Name of the problem solved.
    """

    model: Model
    p: np.ndarray
    chains: ControlChains
    free_controls: tuple[str, ...]
    scheme: CollocationScheme
    fractions: np.ndarray
    nodes: Guess
    objective_term: Term | None = None
    objective: float = float("nan")
    problem: str = ""

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_solution(cls, solution: OcpSolution) -> OptimalOrbit:
        """From an :class:`~laksa_ocp.ocp.solve.OcpSolution` (with its transcription)."""
        tr = solution.transcription
        if tr is None:
            raise ValueError("the solution carries no transcription; use OptimalOrbit.from_saved")
        return cls(
            model=tr.model,
            p=np.asarray(tr.p, float),
            chains=tr.chains,
            free_controls=tuple(tr.spec.free_controls),
            scheme=tr.scheme,
            fractions=np.asarray(tr.fractions, float),
            nodes=solution.nodes,
            objective_term=tr.spec.objective[0] if tr.spec.objective else None,
            objective=float(solution.objective),
            problem=solution.problem,
        )

    @classmethod
    def from_saved(
        cls,
        saved: SavedSolution,
        problem: SavedProblem,
        parameters: Mapping[str, float] | None = None,
    ) -> OptimalOrbit:
        """From a :class:`~laksa_ocp.ocp.solve.SavedSolution` and the
        :class:`~laksa_ocp.problems.Problem` it solves (model, parameters, ``[ocp]``).

        ``parameters`` (SI, by name) replace the problem's values: the parameters the
        solution was computed at when they differ from the problem file's, e.g. a
        power-curve point's wind speed (:func:`saved_parameters` reads them)."""
        g = saved.grid
        missing = [k for k in ("fractions", "degree", "scheme", "extra_derivatives") if k not in g]
        if missing:
            raise ValueError(f"the saved solution lacks the grid entries {missing}")
        if problem.ocp is not None:
            chains = ControlChains.for_spec(problem.model, problem.p, problem.ocp.spec)
        else:
            chains = ControlChains.of(problem.model, int(g["extra_derivatives"]))
        names = list(problem.model.state_names) + chains.state_names
        if "state_names" in g and list(g["state_names"]) != names:
            raise ValueError(
                f"saved state names {g['state_names']} do not match problem '{problem.name}': {names}"
            )
        spec = problem.ocp.spec if problem.ocp is not None else None
        free = tuple(spec.free_controls) if spec is not None else tuple(ch[0] for ch in chains.chains)
        p = np.array(problem.p, float)
        names = list(problem.model.parameter_names)
        for name, value in (parameters or {}).items():
            if name not in names:
                raise ValueError(f"saved parameter '{name}' is not a parameter of {problem.name}")
            p[names.index(name)] = float(value)
        return cls(
            model=problem.model,
            p=p,
            chains=chains,
            free_controls=free,
            scheme=collocation_scheme(int(g["degree"]), str(g["scheme"])),
            fractions=np.asarray(g["fractions"], float),
            nodes=saved.nodes,
            objective_term=spec.objective[0] if spec is not None and spec.objective else None,
            objective=float(saved.summary.get("objective", float("nan"))),
            problem=saved.problem,
        )

    # -- sizes and names -----------------------------------------------------------------
    @property
    def period(self) -> float:
        """Period ``T`` (tau)."""
        return float(self.nodes.T)

    @property
    def time_scale(self) -> float:
        """Seconds per tau."""
        return float(self.model.reference_scales(self.p)[1])

    @property
    def ny(self) -> int:
        return self.model.n_states

    @property
    def state_names(self) -> list[str]:
        """Names of the augmented state ``x = [y; z]``."""
        return self.model.state_names + self.chains.state_names

    @cached_property
    def free_chain_states(self) -> list[int]:
        """Indices (in ``z``) of the chain states of the optimised controls."""
        free = set(self.free_controls)
        out, i = [], 0
        for ch in self.chains.chains:
            for _ in ch[:-1]:
                if ch[0] in free:
                    out.append(i)
                i += 1
        return out

    @cached_property
    def free_decisions(self) -> list[int]:
        """Indices (in ``v``) of the decisions of the optimised controls."""
        free = set(self.free_controls)
        return [i for i, ch in enumerate(self.chains.chains) if ch[0] in free]

    @property
    def flown_indices(self) -> list[int]:
        """Indices in ``x`` of the flown state ``[y; z_free]`` (the closed-loop state)."""
        return list(range(self.ny)) + [self.ny + i for i in self.free_chain_states]

    @property
    def flown_names(self) -> list[str]:
        names = self.state_names
        return [names[i] for i in self.flown_indices]

    @property
    def starts(self) -> np.ndarray:
        """Interval starts (tau)."""
        return self.period * np.concatenate([[0.0], np.cumsum(self.fractions)[:-1]])

    @property
    def lengths(self) -> np.ndarray:
        """Interval lengths (tau)."""
        return self.period * self.fractions

    # -- the orbit as functions of time --------------------------------------------------
    @cached_property
    def x(self) -> PiecewisePolynomial:
        """Augmented state ``x*(tau)``: the collocation polynomials."""
        L = monomial_table(self.scheme)  # (d+1, d+1)
        coeffs = np.einsum("kir,rj->kij", self.nodes.X, L)
        offsets = self.winding_offsets
        return PiecewisePolynomial(
            self.starts, self.lengths, self.period, coeffs, offsets if np.any(offsets) else None
        )

    @cached_property
    def winding_offsets(self) -> np.ndarray:
        """``x(T) - x(0)`` of the augmented state: whole turns of the angles that wind
        (e.g. the heading on a loop), zero for the others."""
        jump = np.asarray(self.nodes.XN, float) - np.asarray(self.nodes.X[0, :, 0], float)
        turns = np.round(jump / (2 * np.pi))
        angles = np.array([self.state_quantity(n) == "angle" for n in self.state_names])
        return np.where(angles & (turns != 0), 2 * np.pi * turns, 0.0)

    @cached_property
    def v(self) -> PiecewisePolynomial:
        """Decisions ``v*(tau)`` (piecewise constant)."""
        return PiecewisePolynomial(self.starts, self.lengths, self.period, self.nodes.V[:, :, None])

    def x0(self) -> np.ndarray:
        """Flown initial state ``[y; z_free]`` at ``tau = 0`` (the first node)."""
        return np.asarray(self.nodes.X[0, :, 0], float)[self.flown_indices]

    def interval_end_states(self) -> np.ndarray:
        """Augmented state at every interval boundary, ``(N + 1, nx)`` (nodes)."""
        return np.vstack([self.nodes.X[:, :, 0], self.nodes.XN[None, :]])

    def state_scales(self) -> np.ndarray:
        """Scale of each flown state for relative errors (as
        :func:`~laksa_ocp.ocp.solve.state_scales`: the largest magnitude reached along the
        orbit by any state of the same quantity)."""
        X = self.nodes.X.transpose(0, 2, 1).reshape(-1, self.nodes.X.shape[1])
        peak = np.max(np.abs(X), axis=0)
        names = self.state_names
        q = [self.state_quantity(n) for n in names]
        group = {qq: max(peak[i] for i in range(len(q)) if q[i] == qq) for qq in set(q)}
        scales = np.array([max(group[qq], 1e-12) for qq in q])
        return scales[self.flown_indices]

    def decision_scales(self) -> np.ndarray:
        """Largest magnitude of each free decision along the orbit (floored at 1e-12)."""
        V = self.nodes.V[:, self.free_decisions]
        return np.maximum(np.max(np.abs(V), axis=0), 1e-12)

    def state_quantity(self, name: str) -> str:
        if name in self.model.state_names:
            return self.model.states[self.model.state_index(name)].quantity
        return self.chains.quantity(name)

    def si_factors(self) -> np.ndarray:
        """SI factor of each flown state."""
        return np.array([self.model.si_factor(self.state_quantity(n), self.p) for n in self.flown_names])

    def explicit_dynamics(self) -> ca.Function:
        """``Function(tau, x, v) -> xdot`` of the augmented system (full ``x``, ``v``),
        with the model's explicit ODE at the orbit's parameters."""
        nx, nv = len(self.state_names), len(self.chains.decision_names)
        tau, x, v = ca.SX.sym("tau"), ca.SX.sym("x", nx), ca.SX.sym("v", nv)
        y, z = x[: self.ny], x[self.ny :]
        u = self.chains.controls(z, v)
        xdot = ca.vertcat(self.model.ode(tau, y, u, self.p), self.chains.derivatives(z, v))
        return ca.Function("augmented_ode", [tau, x, v], [xdot], ["tau", "x", "v"], ["xdot"])


POINT_FILE = "point.json"


def saved_parameters(folder: str | Path) -> dict[str, float]:
    """The parameters (SI, by name) a saved solution was computed at where they differ
    from its problem file's: a power-curve point's ``point.json`` records them (see
    :meth:`~laksa_ocp.ocp.power_curve.PowerCurve.write`); ``{}`` for a folder without one.

    Raises
    ------
    ResultFileError
        If ``point.json`` is unreadable or its ``parameters`` are not numbers by name.
    """
    path = Path(folder) / POINT_FILE
    if not path.is_file():
        return {}
    try:
        info = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultFileError(f"{path}: not valid JSON: {exc}") from None
    values = info.get("parameters", {}) if isinstance(info, dict) else None
    if not isinstance(values, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in values.values()
    ):
        raise ResultFileError(f"{path}: 'parameters' must map parameter names to numbers")
    return {str(k): float(v) for k, v in values.items()}


def saved_orbit(folder: str | Path, problem: str | None = None) -> tuple[Problem, OptimalOrbit]:
    """The problem and the optimal orbit of a solution folder (written by ``laksa-ocp
    optimize --out`` or a power curve), both at the parameters the solution was
    computed at (:func:`saved_parameters` over the problem file's).

    Parameters
    ----------
    folder
        The solution folder.
    problem
        The problem it solves, a bundled name or a TOML file (default: the one recorded
        in the folder); a bundled problem other than the recorded one is refused.

    Returns
    -------
    tuple
        ``(problem, orbit)``: a :class:`~laksa_ocp.problems.Problem` and its
        :class:`OptimalOrbit`.

    Raises
    ------
    LaksaError
        No problem recorded or given, another bundled problem, a saved solution that
        does not fit the problem, or saved parameters outside their ranges.
    """
    from ..exceptions import LaksaError
    from ..problems import load_problem
    from .solve import load_solution

    saved = load_solution(folder)
    name = problem or saved.problem
    if not name:
        raise LaksaError(f"{folder}: no problem recorded; give it with --problem")
    prob = load_problem(name)
    if saved.problem and prob.name != saved.problem and Path(name).suffix != ".toml":
        raise LaksaError(
            f"{folder}: the law was computed for problem '{saved.problem}', not '{prob.name}'; "
            "fly it on its own problem (change the plant with --set or --wind)"
        )
    point = saved_parameters(folder)
    if point:
        where = Path(folder) / POINT_FILE
        prob.parameters = prob.parameters.replace(point, source=f"{prob.parameters.source} at {where}")
    try:
        return prob, OptimalOrbit.from_saved(saved, prob, point)
    except ValueError as exc:
        raise LaksaError(f"{folder}: {exc}") from None
