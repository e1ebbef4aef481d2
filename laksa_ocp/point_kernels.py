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
from typing import Any

import casadi as ca
import numpy as np

from .model import Model
from .native import BufferedCall, compilation_enabled, compile_group
from .quantities import quantity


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
    outputs: ca.Function | None = None

    def buffered(self, name: str) -> BufferedCall:
        """Zero-copy call (:class:`~laksa_ocp.native.BufferedCall`) of the function
        ``name`` (``"residual"``, ``"jacobian"``, ``"linearisation"`` or ``"outputs"``),
        built on first use and kept: each output read, every input set."""
        calls = self.__dict__.setdefault("_buffered", {})
        if name not in calls:
            fn = getattr(self, name)
            calls[name] = BufferedCall(fn, fn.name_in(), fn.name_out())
        return calls[name]

    def dense_linearisation(
        self, y: np.ndarray, u: np.ndarray, p: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` at a point as dense NumPy arrays (one zero-copy call)."""
        call = self.buffered("linearisation")
        call.set_inputs(y=y, u=u, p=p)
        call.evaluate()
        layouts = self.__dict__.get("_dense_layouts")
        if layouts is None:
            layouts = [_DenseLayout(self.linearisation.sparsity_out(k)) for k in range(2)]
            self.__dict__["_dense_layouts"] = layouts
        return tuple(lay.dense(call.output_buffer(n)) for lay, n in zip(layouts, ("A", "B"), strict=True))

    def output_values(self, model: Model, y: np.ndarray, u: np.ndarray, p: np.ndarray) -> dict[str, Any]:
        """Every output at ``(y, u)`` in SI, as :meth:`Model.evaluate_outputs` gives them
        (one call of the stacked output function)."""
        call = self.buffered("outputs")
        call.set_inputs(y=y, u=u, p=p)
        call.evaluate()
        factors, layout = self._output_layout(model, p)
        scaled = call.output_buffer("h") * factors
        return {name: scaled[at] for name, at in layout}

    def _output_layout(self, model: Model, p: np.ndarray) -> tuple[np.ndarray, list[tuple[str, Any]]]:
        """SI factor of every component of the stacked outputs (kept for the last
        ``p``) and where each output is in them: an index for a scalar, a slice for a
        vector."""
        scales = model.reference_scales(p)
        last = self.__dict__.get("_last_output_layout")
        if last is None or last[0] != scales:
            factors = [quantity(v.quantity).scale(*scales) for v in model.outputs]
            sizes = [v.size for v in model.outputs]
            starts = np.cumsum([0, *sizes])[:-1].tolist()
            layout = [
                (v.name, slice(at, at + v.size) if v.size > 1 else at)
                for v, at in zip(model.outputs, starts, strict=True)
            ]
            last = (scales, np.repeat(np.asarray(factors, dtype=float), sizes), layout)
            self.__dict__["_last_output_layout"] = last
        return last[1], last[2]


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


#: common subexpressions merged (the same operations, so the same numbers): a quarter
#: fewer instructions in the exact Jacobians (KiteSurf 67k -> 51k), faster to compile
#: and to run
_CSE = {"cse": True}


def _build(model: Model, tau0: float, compiled: bool) -> PointKernels:
    y = ca.SX.sym("y", model.n_states)
    u = ca.SX.sym("u", model.n_controls)
    p = ca.SX.sym("p", model.n_parameters)
    g = model.ode(tau0, y, u, p)
    names = ["y", "u", "p"]
    residual = ca.Function("trim_residual", [y, u, p], [g], names, ["g"], _CSE)
    A, B = ca.jacobian(g, y), ca.jacobian(g, u)
    lin = ca.Function("point_linearisation", [y, u, p], [A, B], names, ["A", "B"], _CSE)
    h = model.output_function(tau0, y, u, p)
    h = ca.densify(ca.vertcat(*[ca.vec(v) for v in (h if isinstance(h, (list, tuple)) else [h])]))
    outs = ca.Function("point_outputs", [y, u, p], [h], names, ["h"], _CSE)
    if compiled:
        group = compile_group([residual, lin, outs], label=f"{model.name}_point", force=True)
        if group.compiled:
            f = group.functions
            lin_c = f["point_linearisation"]
            return PointKernels(f["trim_residual"], lin_c, _first(lin_c), True, f["point_outputs"])
    return PointKernels(residual, lin, _first(lin), False, outs)


def _first(fn: ca.Function) -> ca.Function:
    """``fn``'s first output alone (an MX call of ``fn``: no second copy of its code)."""
    args = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    return ca.Function("trim_jacobian", args, [fn(*args)[0]], fn.name_in(), ["A"])


class _DenseLayout:
    """Where the (column-major) nonzeros of a sparsity pattern go in its dense matrix."""

    def __init__(self, pattern: ca.Sparsity):
        self.shape = (pattern.size1(), pattern.size2())
        self.rows = np.asarray(pattern.row(), dtype=int)
        self.cols = np.repeat(np.arange(pattern.size2()), np.diff(pattern.colind()))

    def dense(self, nonzeros: np.ndarray) -> np.ndarray:
        out = np.zeros(self.shape)
        out[self.rows, self.cols] = nonzeros
        return out
