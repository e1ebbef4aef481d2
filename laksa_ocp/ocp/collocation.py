"""Direct collocation of an :class:`~laksa_ocp.ocp.spec.OcpSpec` on any model.

The augmented state is ``x = [y; z]``: the model states and the control-chain states;
the decisions per interval are the highest control derivatives ``v`` (piecewise
constant). Dynamics enter through the model's implicit form ``E(y) ydot = f``:

    [E 0; 0 I] (sum_r C[r, j] x_r) = h [f; zdot]   at each collocation point j,

so no mass matrix is inverted. Time is dimensionless (tau), the horizon ``T`` a decision
variable when free. One SX function per interval is mapped over the grid and called on
MX, which keeps the NLP graph small and fast to build.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from ..model import Model
from .chains import ControlChains
from .constraints import NONLINEAR_BLOCKS, assemble, constraint_name, violations
from .derivatives import structured_hessian, structured_jacobian
from .dynamics_constraints import build_point_functions, residual_row_scale
from .grids import boundary_index, interval_starts, node_times
from .homotopy import homotopy_cost, homotopy_parameters
from .layout import Guess, NlpLayout, pack, unpack, unpack_symbolic
from .objective import objective, term_weights
from .path_constraints import output_bound_labels, variable_bounds
from .scheme import CollocationScheme, collocation_scheme
from .spec import Collocation, OcpSpec
from .terms import TermImpl, build_term


@dataclass
class Transcription:
    """The NLP of an optimal-control problem (built on construction).

    It coordinates the parts, each in its module: the variable layout
    (:mod:`~laksa_ocp.ocp.layout`), the dynamics at the collocation points
    (:mod:`~laksa_ocp.ocp.dynamics_constraints`), the path constraints
    (:mod:`~laksa_ocp.ocp.path_constraints`), the other constraints
    (:mod:`~laksa_ocp.ocp.constraints`), the objective (:mod:`~laksa_ocp.ocp.objective`),
    the homotopy (:mod:`~laksa_ocp.ocp.homotopy`), the exact derivatives
    (:mod:`~laksa_ocp.ocp.derivatives`) and the time grids (:mod:`~laksa_ocp.ocp.grids`).
    """

    model: Model
    p: np.ndarray
    spec: OcpSpec
    #: the model parameters are NLP parameters: :meth:`set_parameters` changes them and
    #: the same NLP (and its solvers, kept in :attr:`solver_cache`) solves again
    parametric: bool = False
    scheme: CollocationScheme = field(init=False)
    chains: ControlChains = field(init=False)
    #: per-point derivative kernels, built on first use; they do not depend on the grid,
    #: so :meth:`on_grid` shares them with the transcriptions it makes
    point_kernels: dict[str, ca.Function] = field(init=False, default_factory=dict, repr=False)
    #: built IPOPT solvers and structured derivatives of a parametric transcription, by
    #: their settings (see :func:`laksa_ocp.ocp.solve.build_solver`); ``None``: not kept
    solver_cache: dict | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        m, spec = self.model, self.spec
        self.p = np.asarray(self.p, float)
        self.length, self.time_scale, self.force = m.reference_scales(self.p)
        #: the model parameters as the point functions see them (an SX symbol when
        #: parametric, else the numbers) and their MX symbol in the NLP (or ``None``)
        self.p_point = ca.SX.sym("p", self.p.size) if self.parametric else None
        self.p_nlp = ca.MX.sym("p_model", self.p.size) if self.parametric else None
        if self.parametric:
            self.solver_cache = {}
        self.scheme = collocation_scheme(spec.collocation.degree, spec.collocation.scheme)
        self.chains = ControlChains.for_spec(m, self.p, spec)
        self.state_names = m.state_names + self.chains.state_names
        self.decision_names = self.chains.decision_names
        self.ny, self.nz = m.n_states, len(self.chains.state_names)
        self.nx, self.nv = self.ny + self.nz, len(self.decision_names)
        self.N, self.d = spec.collocation.intervals, spec.collocation.degree
        self.fractions = np.asarray(spec.collocation.fractions())
        self.terms: list[TermImpl] = [build_term(t.kind, t.options, m) for t in spec.objective]
        self._validate()
        self._row_scale = ca.DM(residual_row_scale(self))
        build_point_functions(self)
        self.bound_labels = output_bound_labels(self.output_bounds)
        self._build_nlp()

    def on_grid(self, collocation: Collocation) -> Transcription:
        """The same problem on another grid, sharing this transcription's per-point
        derivative kernels."""
        other = Transcription(
            self.model, self.p, replace(self.spec, collocation=collocation), parametric=self.parametric
        )
        other.point_kernels = self.point_kernels
        return other

    def set_parameters(self, p: np.ndarray) -> None:
        """Solve next at the model parameters ``p`` (a parametric transcription only).

        The NLP's scaling (reference length, time and force, the SI factors of bounds and
        chain constants) stays that of the parameters it was built with, so a change that
        moves the reference scales (e.g. the tether length of some models) needs a new
        transcription; a wind speed, a tether property or an aero coefficient does not.
        """
        if not self.parametric:
            raise ValueError("set_parameters needs a transcription built with parametric=True")
        p = np.asarray(p, float).ravel()
        if p.shape != self.p.shape:
            raise ValueError(f"expected {self.p.size} model parameters, got {p.size}")
        scales = np.asarray(self.model.reference_scales(p), float)
        built = np.array([self.length, self.time_scale, self.force])
        if not np.allclose(scales, built, rtol=1e-12, atol=0.0):
            raise ValueError(
                f"these parameters change the reference scales {tuple(built)} -> {tuple(scales)}; "
                "the NLP is scaled by them: build a new transcription"
            )
        self.p = p

    def model_parameter_symbols(self) -> list[ca.SX]:
        """The extra input of the point and interval functions: ``[p]`` when parametric."""
        return [self.p_point] if self.parametric else []

    @property
    def point_parameters(self) -> ca.SX | np.ndarray:
        """What the point functions are built with: the symbol when parametric, else
        the numbers (folded into the kernels)."""
        return self.p_point if self.parametric else self.p

    # -- helpers -------------------------------------------------------------------
    def si(self, quantity_name: str) -> float:
        return self.model.si_factor(quantity_name, self.p)

    def state_quantity(self, name: str) -> str:
        if name in self.model.state_names:
            return self.model.states[self.model.state_index(name)].quantity
        return self.chains.quantity(name)

    def _validate(self) -> None:
        m, spec = self.model, self.spec
        known = set(self.state_names) | set(self.decision_names) | set(m.output_names)
        for b in spec.bounds:
            if b.name not in known:
                raise KeyError(
                    f"bound on unknown variable '{b.name}'; states: {self.state_names}, "
                    f"decisions: {self.decision_names}, outputs: see model.output_names"
                )
        names = list(spec.initial) + list(spec.final) + [wp.name for wp in spec.waypoints]
        names += list(spec.windings)
        for name in names + ([spec.phase_fix[0]] if spec.phase_fix else []):
            if name not in self.state_names:
                raise KeyError(f"boundary condition on unknown state '{name}'")
        for c in list(spec.free_controls) + list(spec.fixed_controls):
            if c not in self.chains.base_controls:
                raise KeyError(f"'{c}' is not a base control of model '{m.name}'")

    @property
    def winding_offsets(self) -> np.ndarray:
        """``x(T) - x(0)`` of a periodic solution: 2 pi per declared winding."""
        off = np.zeros(self.nx)
        for name, turns in self.spec.windings.items():
            off[self.state_names.index(name)] = 2 * np.pi * turns
        return off

    # -- NLP -----------------------------------------------------------------------
    def _build_nlp(self) -> None:
        spec, N = self.spec, self.N
        free_T = spec.horizon.fixed is None
        lay = NlpLayout.of(N, self.nx, self.nv, self.d, free_T, spec.collocation.controls())
        self.control_of, self.n_w, self.T_index = lay.control_of, lay.n_w, lay.T_index
        self.X_index, self.V_index, self.XN_index = lay.X_index, lay.V_index, lay.XN_index
        w = ca.MX.sym("w", self.n_w)
        T = w[0] if free_T else ca.MX(spec.horizon.fixed / self.time_scale)
        Xs, Vs, XN = lay.symbols(w, self.nx, self.d)
        h = T * ca.DM(self.fractions).T
        t0 = T * ca.DM(interval_starts(self.fractions)).T
        nodes_V = ca.horzcat(*Vs) if self.nv else ca.MX(0, N)
        pm = [self.p_nlp] if self.parametric else []
        res, bnd = self.interval.map(N)(ca.horzcat(*Xs), nodes_V, h, t0, *pm)
        x_end = self.interval_end.map(N)(ca.horzcat(*Xs))
        quad = self.interval_quadrature.map(N)(ca.horzcat(*Xs), nodes_V, h, t0, *pm)
        cons = assemble(self, Xs, XN, res, x_end, bnd)
        J, term_values = objective(self, quad, T)
        self.blocks = cons.blocks
        self._term_weights = term_weights(self)
        J_total, P = homotopy_cost(self, w, J)
        if self.parametric:  # the model parameters follow the homotopy's
            P = ca.vertcat(P, self.p_nlp)
        self.n_P = P.numel()
        self.nlp = {"x": w, "f": J_total, "g": ca.vertcat(*cons.g), "p": P}
        # the linear constraints alone (their Jacobian is a constant, see
        # laksa_ocp.ocp.derivatives.structured_jacobian)
        self.linear_g = ca.vertcat(
            *[g for b, g in zip(cons.blocks, cons.g, strict=True) if b.name not in NONLINEAR_BLOCKS]
        )
        self.lbg, self.ubg = np.concatenate(cons.lbg), np.concatenate(cons.ubg)
        self._terms = ca.Function("terms", [w, *pm], [ca.vertcat(*term_values)])
        self.lbw, self.ubw = variable_bounds(self)

    def parameters(self, s: float = 1.0, rho: float = 0.0, reference: np.ndarray | None = None) -> np.ndarray:
        """NLP parameter vector of the homotopy ``s * J + (1 - s) * rho * |X - X_ref|^2``
        (see :mod:`laksa_ocp.ocp.homotopy`), followed by the model parameters when
        parametric."""
        hom = homotopy_parameters(self, s, rho, reference)
        return np.concatenate([hom, self.p]) if self.parametric else hom

    def term_function(self, w: np.ndarray) -> ca.DM:
        """Every objective term's value in SI at the NLP vector ``w`` (and the current
        model parameters)."""
        return self._terms(w, self.p) if self.parametric else self._terms(w)

    def model_parameters_of(self, P: ca.MX) -> list[ca.MX]:
        """The model-parameter part of an NLP parameter symbol ``P`` (``[]`` unless
        parametric), for functions that take the NLP's ``p``."""
        return [P[self.n_P - self.p.size :]] if self.parametric else []

    def structured_hessian(self) -> ca.Function | None:
        """Exact Hessian of the Lagrangian, interval by interval (``None`` when a term's
        combination is not affine), see :mod:`laksa_ocp.ocp.derivatives`."""
        return structured_hessian(self)

    def structured_jacobian(self) -> ca.Function:
        """Constraint Jacobian, interval by interval (:mod:`laksa_ocp.ocp.derivatives`)."""
        return structured_jacobian(self)

    # -- packing and grids ---------------------------------------------------------
    def unpack_symbolic(self, w: ca.MX) -> dict[str, ca.MX]:
        """Node matrices of a symbolic NLP vector: ``X`` (nx x N(d+1)), ``V`` (nv x N)."""
        return unpack_symbolic(self, w)

    def pack(self, guess: Guess) -> np.ndarray:
        """The NLP vector of ``guess`` (clipped to the variable bounds)."""
        return pack(self, guess)

    def unpack(self, w: np.ndarray) -> Guess:
        """The node values of an NLP vector."""
        return unpack(self, w)

    def boundary_index(self, fraction: float) -> int:
        """Index ``k`` of the interval boundary nearest ``fraction`` of the horizon
        (``0``: the start, ``N``: the end)."""
        return boundary_index(self, fraction)

    def node_times(self, T: float) -> np.ndarray:
        """Dimensionless times of every node, shape ``(N, d + 1)``."""
        return node_times(self, T)

    def violations(self, g: np.ndarray, top: int = 5) -> list[tuple[str, float]]:
        """The worst-violated constraints by name."""
        return violations(self, g, top)

    def constraint_name(self, i: int) -> str:
        return constraint_name(self, i)

    @property
    def size(self) -> dict[str, int]:
        return {"variables": self.n_w, "constraints": int(self.lbg.size)}


def guess_from_samples(tr: Transcription, T: float, sample) -> Guess:
    """Guess from a function ``sample(tau) -> (x, v)`` of dimensionless time."""
    times = tr.node_times(T)
    X = np.zeros((tr.N, tr.nx, tr.d + 1))
    V = np.zeros((tr.N, tr.nv))
    for k in range(tr.N):
        for j in range(tr.d + 1):
            X[k, :, j], vv = sample(times[k, j])
            if j == 0:
                V[k] = vv
    XN, _ = sample(T)
    return Guess(X=X, XN=XN, V=V, T=T)
