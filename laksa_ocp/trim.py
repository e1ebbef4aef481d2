"""Equilibrium (trim) states by exact Newton on the AD Jacobian.

By default the residual is the full right-hand side ``dy/dtau = g(tau0, y, u, p)`` with
constant controls, so every state is an unknown (the rates come out zero). The Jacobian is
the exact CasADi one (sparse), the Newton step uses a backtracking line search on the
residual norm when a full step does not decrease it.

A *subset trim* solves only some states (``free_states``; the others keep their guess
values) for as many chosen equations (``residuals``). A residual is named either by a
state, meaning that state's component of ``dy/dtau``, or by a model output,
``"<output>"`` for a scalar or ``"<output>[k]"`` for component ``k`` (0-based) of a vector
output. This reproduces equilibrium finders that fix some coordinates by symmetry or
solve a reduced balance, e.g. LAKSA's KiteAcrobat one (``gamma, theta`` with zero
generalised momenta, equations ``dp_gamma/dt = dp_theta/dt = 0``).
"""

from __future__ import annotations

import math
import threading
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, TypedDict

import casadi as ca
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .checks import ArgumentError
from .exceptions import ConvergenceError
from .model import Model
from .native import BufferedCall
from .point_kernels import point_kernels
from .quantities import quantity
from .results import Equilibrium
from .stability import jacobians, modes, state_space

if TYPE_CHECKING:
    from typing_extensions import Unpack


@dataclass(frozen=True)
class TrimOptions:
    """Newton settings.

    Attributes
    ----------
    tol
        Converged when ``|g|_inf <= tol``. The KiteSurf mass matrix is ill-conditioned
        (eigenvalues 1.6e-5 to 1.2), so round-off floors the residual near 1e-11.
    max_iter
        Maximum Newton steps.
    line_search
        Halve the step (down to ``min_step``) while the residual does not decrease.
    stall_tol
        If a step changes ``y`` by less than this (relative), stop; accepted as
        converged when the residual is below ``stall_accept``.
    """

    tol: float = 1e-11
    max_iter: int = 100
    line_search: bool = True
    min_step: float = 1e-4
    stall_tol: float = 1e-14
    stall_accept: float = 1e-8
    #: residual and Jacobian as compiled C (True), interpreted (False) or as
    #: ``$LAKSA_OCP_COMPILE`` says (None); see :mod:`laksa_ocp.point_kernels`
    compiled: bool | None = None


@dataclass
class TrimResult:
    """Raw Newton result."""

    y: np.ndarray
    residual: float
    iterations: int
    history: list[float]


def residual_functions(
    model: Model, tau0: float = 0.0, compiled: bool | None = None
) -> tuple[ca.Function, ca.Function]:
    """Residual ``g(y, u, p)`` and its sparse Jacobian ``dg/dy`` at time ``tau0``
    (built once per model, see :func:`laksa_ocp.point_kernels.point_kernels`)."""
    k = point_kernels(model, tau0, compiled)
    return k.residual, k.jacobian


def _residual_expressions(
    model: Model, tau0: float, y: ca.SX, u: ca.SX, p: ca.SX, residuals: Sequence[str]
) -> ca.SX:
    """The residual components named in ``residuals`` (see the module docstring)."""
    g = model.ode(tau0, y, u, p)
    outs = model.output_function(tau0, y, u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    by_output = dict(zip(model.output_names, outs, strict=True))
    parts = []
    for entry in residuals:
        name, comp = entry, None
        if entry.endswith("]") and "[" in entry:
            name, _, idx = entry[:-1].partition("[")
            try:
                comp = int(idx)
            except ValueError:
                raise ValueError(f"residual '{entry}': component must be an integer") from None
        if comp is None and name in model.state_names:
            if name in by_output:
                raise ValueError(f"residual '{entry}' is both a state and an output name")
            parts.append(g[model.state_index(name)])
            continue
        if name not in by_output:
            raise ValueError(
                f"residual '{entry}' is neither a state ({', '.join(model.state_names)}) "
                f"nor an output of model '{model.name}'"
            )
        expr = by_output[name]
        size = model.output(name).size
        if comp is None:
            if size != 1:
                raise ValueError(f"residual '{entry}': output has {size} components, give '{name}[k]'")
            comp = 0
        if not 0 <= comp < size:
            raise ValueError(f"residual '{entry}': component outside 0..{size - 1}")
        parts.append(ca.vec(expr)[comp])
    return ca.vertcat(*parts)


def subset_residual_functions(
    model: Model,
    free_states: Sequence[str],
    residuals: Sequence[str] | None = None,
    tau0: float = 0.0,
) -> tuple[ca.Function, ca.Function]:
    """Residual ``r(x, y_base, u, p)`` of a subset trim and its Jacobian ``dr/dx``.

    Parameters
    ----------
    model
        The model.
    free_states
        Names of the unknown states ``x``; the others are taken from ``y_base``.
    residuals
        Equations (state names or output components, see the module docstring);
        default: the ``dy/dtau`` components of the free states. As many as free states.
    tau0
        Time at which the residual is evaluated.
    """
    free = list(free_states)
    for n in free:
        model.state_index(n)
    if len(set(free)) != len(free):
        raise ValueError("free_states has repeated names")
    eqs = list(free if residuals is None else residuals)
    if len(eqs) != len(free):
        raise ValueError(f"{len(eqs)} residual(s) for {len(free)} free state(s): the system must be square")
    x = ca.SX.sym("x", len(free))
    y_base = ca.SX.sym("y_base", model.n_states)
    u = ca.SX.sym("u", model.n_controls)
    p = ca.SX.sym("p", model.n_parameters)
    idx = [model.state_index(n) for n in free]
    y = ca.vertcat(*[x[idx.index(i)] if i in idx else y_base[i] for i in range(model.n_states)])
    r = _residual_expressions(model, tau0, y, u, p, eqs)
    res = ca.Function("subset_trim_residual", [x, y_base, u, p], [r])
    jac = ca.Function("subset_trim_jacobian", [x, y_base, u, p], [ca.jacobian(r, x)])
    return res, jac


class _NewtonCalls:
    """Zero-copy calls of a residual/Jacobian pair and what the Newton loop reads of
    them: the Jacobian's pattern as index arrays, the input and output buffers."""

    def __init__(self, residual: ca.Function, jacobian: ca.Function):
        self.residual, self.jacobian = residual, jacobian
        self.res_call = BufferedCall(residual, residual.name_in(), [residual.name_out(0)])
        self.jac_call = BufferedCall(jacobian, jacobian.name_in(), [jacobian.name_out(0)])
        self.res_fixed, self.jac_fixed = residual.name_in()[1:], jacobian.name_in()[1:]
        self.res_y = self.res_call.input_buffer(residual.name_in(0))
        self.jac_y = self.jac_call.input_buffer(jacobian.name_in(0))
        self.res_out = self.res_call.output_buffer(residual.name_out(0))
        self.jac_out = self.jac_call.output_buffer(jacobian.name_out(0))
        pattern = jacobian.sparsity_out(0)
        self.shape = (pattern.size1(), pattern.size2())
        self.colind, self.rows = np.asarray(pattern.colind()), np.asarray(pattern.row())
        self.cols = np.repeat(np.arange(pattern.size2()), np.diff(self.colind))

    def set_fixed(self, args: tuple) -> None:
        """The inputs after the unknowns, kept for the following calls."""
        self.res_call.set_inputs(**dict(zip(self.res_fixed, args, strict=True)))
        self.jac_call.set_inputs(**dict(zip(self.jac_fixed, args, strict=True)))

    def residual_at(self, y: np.ndarray) -> np.ndarray:
        self.res_y[:] = y
        self.res_call.evaluate()
        return self.res_out.copy()

    def jacobian_nonzeros_at(self, y: np.ndarray) -> np.ndarray:
        """The Jacobian's nonzeros (column-major; the buffer itself, valid until the
        next call)."""
        self.jac_y[:] = y
        self.jac_call.evaluate()
        return self.jac_out


#: zero-copy calls of the residual/Jacobian pairs solved last (building them costs
#: about as much as a Newton step); keyed by identity (the functions kept alive) and
#: by thread (a call's buffers are not shared between threads)
_CALLS: dict[tuple[int, int, int], _NewtonCalls] = {}


def _newton_calls(residual: ca.Function, jacobian: ca.Function) -> _NewtonCalls:
    key = (id(residual), id(jacobian), threading.get_ident())
    hit = _CALLS.get(key)
    if hit is None or hit.residual is not residual or hit.jacobian is not jacobian:
        if len(_CALLS) >= 16:
            _CALLS.pop(next(iter(_CALLS)))
        hit = _CALLS[key] = _NewtonCalls(residual, jacobian)
    return hit


def _max_abs(f: np.ndarray) -> float:
    """``|f|_inf``, ``inf`` when ``f`` has a non-finite entry (``np.max`` propagates
    ``nan``)."""
    m = float(np.abs(f).max())
    return m if math.isfinite(m) else math.inf


def newton(
    residual: ca.Function,
    jacobian: ca.Function,
    y0: np.ndarray,
    args: tuple,
    options: TrimOptions | None = None,
) -> TrimResult:
    """Exact Newton on ``residual(y, *args) = 0``.

    Raises
    ------
    ConvergenceError
        If the iteration does not converge; ``last_iterate`` holds the last ``y``.
    """
    o = options or TrimOptions()
    y = np.asarray(y0, dtype=float).copy()
    # zero-copy calls: the conversions of CasADi's Python interface cost more than a
    # compiled residual
    calls = _newton_calls(residual, jacobian)
    calls.set_fixed(args)
    F = calls.residual_at
    shape, rows, cols, colind = calls.shape, calls.rows, calls.cols, calls.colind
    f = F(y)
    nrm = float(np.abs(f).max())
    history = [nrm]
    for it in range(o.max_iter + 1):
        if nrm <= o.tol:
            return TrimResult(y, nrm, it, history)
        if it == o.max_iter:
            break
        data = calls.jacobian_nonzeros_at(y)
        try:
            if shape[0] > 50:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", spla.MatrixRankWarning)
                    Js = sp.csc_matrix((data.copy(), rows, colind), shape=shape)
                    step = spla.spsolve(Js, -f)
            else:
                Jd = np.zeros(shape)
                Jd[rows, cols] = data
                step = np.linalg.solve(Jd, -f)
        except (np.linalg.LinAlgError, RuntimeError, spla.MatrixRankWarning) as exc:
            raise ConvergenceError(
                f"singular Jacobian at Newton step {it} (|g|_inf = {nrm:.3e}): {exc}",
                last_iterate=y,
                stats={"history": history},
            ) from None
        if not np.isfinite(step).all():
            raise ConvergenceError(
                f"singular Jacobian at Newton step {it} (|g|_inf = {nrm:.3e})",
                last_iterate=y,
                stats={"history": history},
            )
        a = 1.0
        while True:
            y_new = y + a * step
            f_new = F(y_new)
            nrm_new = _max_abs(f_new)
            if not o.line_search or nrm_new < nrm or a <= o.min_step:
                break
            a *= 0.5
        small = np.abs(a * step).max() <= o.stall_tol * (1 + np.abs(y).max())
        y, f, nrm = y_new, f_new, nrm_new
        history.append(nrm)
        if small:
            if nrm <= o.stall_accept:
                return TrimResult(y, nrm, it + 1, history)
            break
    raise ConvergenceError(
        f"Newton did not converge: |g|_inf = {nrm:.3e} after {len(history) - 1} steps (tolerance {o.tol:g})",
        last_iterate=y,
        stats={"history": history},
    )


def trim(
    model: Model,
    p: np.ndarray,
    u: np.ndarray,
    guess: np.ndarray | None = None,
    *,
    tau0: float = 0.0,
    options: TrimOptions | None = None,
    free_states: Sequence[str] | None = None,
    residuals: Sequence[str] | None = None,
) -> TrimResult:
    """Equilibrium of ``model`` for constant controls ``u``.

    Parameters
    ----------
    model
        The model.
    p
        Parameter vector (SI).
    u
        Control vector (dimensionless, model order), including its rates; an
        equilibrium proper has zero rates.
    guess
        Initial state; default ``model.trim_guess``.
    tau0
        Time at which the right-hand side is evaluated (matters only for
        time-dependent wind).
    options
        Newton settings.
    free_states, residuals
        Subset trim (see the module docstring): solve only ``free_states`` (the other
        states keep their ``guess`` values) for the equations ``residuals``. ``None``
        (default) for both: every state, full right-hand side (after the model's
        ``trim_presolve`` subset, if it declares one). ``residuals`` alone selects
        equations for all the states.
    """
    y0 = np.asarray(model.trim_guess if guess is None else guess, dtype=float)
    if y0.size != model.n_states:
        raise ArgumentError("guess", f"{y0.size} entries, the model has {model.n_states} states")
    u = np.asarray(u, float)
    p = np.asarray(p, float)
    if free_states is None and residuals is None:
        res, jac = residual_functions(model, tau0, (options or TrimOptions()).compiled)
        if model.trim_presolve is None:
            return newton(res, jac, y0, (u, p), options)
        # the presolve is LAKSA's plain Newton-Raphson (no line search): on these stiff
        # systems a max-norm line search stalls where the full steps converge
        free, eqs = model.trim_presolve
        plain = replace(options or TrimOptions(), line_search=False)
        pre = trim(model, p, u, y0, tau0=tau0, options=plain, free_states=free, residuals=eqs)
        r = newton(res, jac, pre.y, (u, p), options)
        return TrimResult(r.y, r.residual, pre.iterations + r.iterations, pre.history + r.history[1:])
    free = list(model.state_names if free_states is None else free_states)
    res, jac = subset_residual_functions(model, free, residuals, tau0)
    idx = [model.state_index(n) for n in free]

    def full(x: np.ndarray) -> np.ndarray:
        y = y0.copy()
        y[idx] = x
        return y

    try:
        r = newton(res, jac, y0[idx], (y0, u, p), options)
    except ConvergenceError as exc:
        last = None if exc.last_iterate is None else full(exc.last_iterate)
        raise ConvergenceError(str(exc), last_iterate=last, stats=exc.stats) from None
    return TrimResult(full(r.y), r.residual, r.iterations, r.history)


class TrimKeywords(TypedDict, total=False):
    """The keyword arguments of :func:`trim` that :func:`equilibrium` passes on (see
    :func:`trim` for their meaning)."""

    tau0: float
    options: TrimOptions | None
    free_states: Sequence[str] | None
    residuals: Sequence[str] | None


def equilibrium(
    model: Model,
    p: np.ndarray,
    u: np.ndarray,
    guess: np.ndarray | None = None,
    **keywords: Unpack[TrimKeywords],
) -> Equilibrium:
    """Equilibrium of ``model`` for controls ``u`` with its linear stability.

    Arguments as :func:`trim` (the keywords of :class:`TrimKeywords`). After a subset
    trim ``residual`` is the norm of the equations solved; the Jacobian and eigenvalues
    are always those of the full right-hand side at the solution.

    Returns
    -------
    Equilibrium
        State, eigenvalues and modes of the exact Jacobian, named ``StateSpace``,
        outputs in SI; ``warnings`` (and ``status`` ``"unphysical"``) when the root is
        not a physical equilibrium (compressive or slack lines, the vehicle at or below
        the ground, non-finite values).
    """
    p = np.asarray(p, float)
    u = np.asarray(u, float)
    r = trim(model, p, u, guess, **keywords)
    return equilibrium_result(
        model,
        p,
        r.y,
        u,
        tau0=keywords.get("tau0", 0.0),
        iterations=r.iterations,
        history=r.history,
        residual=r.residual,
        compiled=(keywords.get("options") or TrimOptions()).compiled,
    )


def equilibrium_result(
    model: Model,
    p: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    *,
    tau0: float = 0.0,
    iterations: int = 0,
    history: Sequence[float] = (),
    residual: float | None = None,
    compiled: bool | None = None,
) -> Equilibrium:
    """The :class:`Equilibrium` at the state ``y`` with controls ``u``: exact-Jacobian
    stability, named ``StateSpace``, outputs in SI.

    ``residual``: the norm of the equations solved (default ``|dy/dtau|_inf`` at ``y``);
    ``compiled``: the point kernels compiled or not (see :class:`TrimOptions`).
    """
    A, B = jacobians(model, tau0, y, u, p, compiled=compiled)
    L, T, F = model.reference_scales(p)
    lam, mode_list = modes(A, model.state_names, T)
    if residual is None:
        residual = float(np.max(np.abs(model.rhs(tau0, y, u, p))))
    return Equilibrium(
        y=y,
        controls=u,
        state_names=model.state_names,
        control_names=model.control_names,
        residual=residual,
        iterations=iterations,
        eigenvalues=lam,
        modes=mode_list,
        outputs=point_kernels(model, tau0, compiled).output_values(model, y, u, p),
        units=dict(_output_units(model)),
        jacobian=A,
        statespace=state_space(model, A, B),
        time_scale=T,
        history=list(history),
        state_si=list(_state_si(model, (L, T, F))),
    )


def _output_units(model: Model) -> dict[str, str]:
    """The unit of every output by name (kept with the model)."""
    units = model.__dict__.get("_output_units")
    if units is None:
        units = model.__dict__["_output_units"] = {v.name: v.unit for v in model.outputs}
    return units


def _state_si(model: Model, scales: tuple[float, float, float]) -> list[tuple[float, str]]:
    """``(SI factor, unit)`` of every state for the reference ``scales`` (kept with the
    model for the last scales)."""
    last = model.__dict__.get("_last_state_si")
    if last is None or last[0] != scales:
        L, T, F = scales
        last = (scales, [(quantity(v.quantity).scale(L, T, F), v.unit) for v in model.states])
        model.__dict__["_last_state_si"] = last
    return last[1]
