"""Functions of a model at one point, built once per model and compiled: the trim
residual, its exact Jacobian and the linearisation ``(A, B)``.

Trim (Newton), stability and the equilibrium procedures evaluate the right-hand side and
its Jacobian at single points many times; building their symbolic functions anew at
every call (as each call once did) and evaluating them in CasADi's interpreter cost far
more than the Newton iterations themselves. The functions are kept with the model (one
set per evaluation time ``tau0`` and per mode) and compiled as :mod:`laksa_ocp.native`
decides: one shared object per model structure, at ``-O0`` when the exact Jacobian is
large.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from .model import Model
from .native import compilation_enabled, compile_group


@dataclass(frozen=True, eq=False)
class PointKernels:
    """``residual(y, u, p) -> dy/dtau`` and ``linearisation(y, u, p) -> (A, B)`` at a
    fixed time, with ``A = d(dy/dtau)/dy`` (sparse, exact) and ``B = d(dy/dtau)/du``.

    Attributes
    ----------
    residual, linearisation
        The functions (compiled or interpreted).
    jacobian
        ``Function(y, u, p) -> A`` (the first output of ``linearisation``).
    compiled
        Whether they run as compiled C.
    """

    residual: ca.Function
    linearisation: ca.Function
    jacobian: ca.Function
    compiled: bool


def point_kernels(model: Model, tau0: float = 0.0, compiled: bool | None = None) -> PointKernels:
    """The :class:`PointKernels` of ``model`` at ``tau = tau0`` (built on first use).

    ``compiled``: ``True`` compiled C, ``False`` interpreted, ``None`` as
    ``$LAKSA_OCP_COMPILE`` says (default compiled).
    """
    want = compilation_enabled() if compiled is None else bool(compiled)
    cache = model.__dict__.setdefault("_point_kernels", {})
    key = (float(tau0), want)
    if key not in cache:
        cache[key] = _build(model, float(tau0), want)
    return cache[key]


def _build(model: Model, tau0: float, compiled: bool) -> PointKernels:
    y = ca.SX.sym("y", model.n_states)
    u = ca.SX.sym("u", model.n_controls)
    p = ca.SX.sym("p", model.n_parameters)
    g = model.ode(tau0, y, u, p)
    names = ["y", "u", "p"]
    residual = ca.Function("trim_residual", [y, u, p], [g], names, ["g"])
    A, B = ca.jacobian(g, y), ca.jacobian(g, u)
    lin = ca.Function("point_linearisation", [y, u, p], [A, B], names, ["A", "B"])
    if compiled:
        group = compile_group([residual, lin], label=f"{model.name}_point", force=True)
        if group.compiled:
            f = group.functions
            return PointKernels(
                f["trim_residual"], f["point_linearisation"], _first(f["point_linearisation"]), True
            )
    return PointKernels(residual, lin, _first(lin), False)


def _first(fn: ca.Function) -> ca.Function:
    """``fn``'s first output alone (an MX call of ``fn``: no second copy of its code)."""
    args = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function("trim_jacobian", args, [fn(*args)[0]], fn.name_in(), ["A"])
