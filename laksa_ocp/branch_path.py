"""What an equilibrium branch varies, and its compiled residual.

A branch's parameter ``lam`` is a model parameter, a control held at a value, or a
homotopy between two parameter sets; every variant is one affine path
(:class:`BranchPath`)::

    p(lam) = p0 + lam dp          (SI)
    u(lam) = (u0 + lam du) / s_u(p(lam))

with ``u0, du`` the controls in SI and ``s_u`` their dimensionless scales, so controls
are held in SI while a parameter changes the reference scales. The residual and its
Jacobian extended by the exact ``lam`` derivative are one CasADi function of
``(y, lam, p0, dp, u0, du)`` (:func:`branch_kernel`), compiled to C once per model
structure (:func:`laksa_ocp.ocp.native.compile_function`): one kernel serves every
parameter, control and problem of that model.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from .model import Model
from .quantities import quantity

#: name of the homotopy parameter (runs from 0 at the start set to 1 at the target set)
HOMOTOPY = "homotopy"


@dataclass(frozen=True)
class BranchPath:
    """How the continuation parameter ``lam`` sets parameters and controls.

    ``p(lam) = p0 + lam dp`` (SI) and the controls in SI ``u0 + lam du``.

    Attributes
    ----------
    name
        Name of ``lam`` in tables (a parameter's dotted name, a control's name, or
        ``"homotopy"``).
    unit
        Its SI unit.
    p0, dp, u0, du
        The affine path (SI).
    """

    name: str
    unit: str
    p0: np.ndarray
    dp: np.ndarray
    u0: np.ndarray
    du: np.ndarray

    def parameters(self, lam: float) -> np.ndarray:
        """Parameter vector (SI) at ``lam``."""
        return self.p0 + lam * self.dp

    def controls_si(self, lam: float) -> np.ndarray:
        """Controls in SI at ``lam``."""
        return self.u0 + lam * self.du


def control_si(model: Model, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Dimensionless controls ``u`` in SI for parameters ``p``."""
    return np.asarray(u, float) * np.array([model.si_factor(c.quantity, p) for c in model.controls])


def parameter_path(model: Model, key: str, p: np.ndarray, u: np.ndarray) -> BranchPath:
    """Path along one parameter (dotted name) or one control (its name).

    Parameters
    ----------
    model
        The model.
    key
        A parameter of ``model.parameter_names`` or a control of ``model.control_names``.
    p, u
        Parameters (SI) and dimensionless controls of the problem; the other values stay
        fixed (controls in SI).

    Raises
    ------
    KeyError
        If ``key`` names neither.
    """
    p = np.asarray(p, float)
    u_si = control_si(model, u, p)
    p0, dp = p.copy(), np.zeros_like(p)
    u0, du = u_si.copy(), np.zeros_like(u_si)
    if key in model.parameter_names:
        k = model.parameter_names.index(key)
        p0[k], dp[k] = 0.0, 1.0
        unit = model.parameters[k].unit
    elif key in model.control_names:
        k = model.control_index(key)
        u0[k], du[k] = 0.0, 1.0
        unit = model.controls[k].unit
    else:
        raise KeyError(
            f"'{key}' is neither a parameter nor a control of model '{model.name}'; parameters: "
            f"{', '.join(model.parameter_names)}; controls: {', '.join(model.control_names)}"
        )
    return BranchPath(key, unit, p0, dp, u0, du)


def homotopy_path(
    model: Model, p_start: np.ndarray, u_start: np.ndarray, p_end: np.ndarray, u_end: np.ndarray
) -> BranchPath:
    """Straight path from one parameter/control set (``lam = 0``) to another (``lam = 1``).

    ``u_start``, ``u_end`` are dimensionless controls of their own parameter sets.
    """
    p_start, p_end = np.asarray(p_start, float), np.asarray(p_end, float)
    us, ue = control_si(model, u_start, p_start), control_si(model, u_end, p_end)
    return BranchPath(HOMOTOPY, "-", p_start, p_end - p_start, us, ue - us)


def value_of(path: BranchPath, model: Model, p: np.ndarray, u: np.ndarray) -> float:
    """The value of ``lam`` that a problem's own ``(p, u)`` has on ``path`` (0 for a
    homotopy's start)."""
    if path.name == HOMOTOPY:
        return 0.0
    if path.name in model.parameter_names:
        return float(np.asarray(p, float)[model.parameter_names.index(path.name)])
    k = model.control_index(path.name)
    return float(control_si(model, u, p)[k])


def _path_symbols(model: Model):
    """Symbolic inputs ``(y, lam, p0, dp, u0, du)`` of a :class:`BranchPath`, the
    parameters ``p(lam)``, the dimensionless controls ``u(lam)`` and the scales
    ``(L, T, F)`` of ``p(lam)``."""
    n, nu, n_p = model.n_states, model.n_controls, model.n_parameters
    y = ca.SX.sym("y", n)
    lam = ca.SX.sym("lam")
    p0, dp = ca.SX.sym("p0", n_p), ca.SX.sym("dp", n_p)
    u0, du = ca.SX.sym("u0", nu), ca.SX.sym("du", nu)
    p = p0 + lam * dp
    L, T, F = model.scales(p)
    scale = ca.vertcat(*[quantity(c.quantity).scale(L, T, F) for c in model.controls])
    return [y, lam, p0, dp, u0, du], p, (u0 + lam * du) / scale, (L, T, F)


def branch_kernel(model: Model, tau0: float = 0.0) -> ca.Function:
    """``Function(y, lam, p0, dp, u0, du) -> (g, [g_y g_lam])`` of a :class:`BranchPath`.

    ``g`` is ``dy/dtau`` (dimensionless) with ``p = p0 + lam dp`` and the controls
    ``(u0 + lam du)`` in SI turned dimensionless with the scales of ``p``.
    """
    inputs, p, u, _ = _path_symbols(model)
    y, lam = inputs[0], inputs[1]
    g = model.ode(tau0, y, u, p)
    jac = ca.jacobian(g, ca.vertcat(y, lam))
    names = ["y", "lam", "p0", "dp", "u0", "du"]
    return ca.Function(f"branch_{model.name}", inputs, [g, jac], names, ["g", "jac"])


def branch_outputs(model: Model, tau0: float = 0.0) -> ca.Function:
    """``Function(y, lam, p0, dp, u0, du) -> (outputs in SI..., state SI factors, (L, T, F))``
    on the same path as :func:`branch_kernel` (mapped over all points of a branch)."""
    inputs, p, u, (L, T, F) = _path_symbols(model)
    outs = model.output_function(tau0, inputs[0], u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    si = [ca.vec(o) * quantity(v.quantity).scale(L, T, F) for o, v in zip(outs, model.outputs, strict=True)]
    factors = ca.vertcat(*[quantity(v.quantity).scale(L, T, F) for v in model.states])
    return ca.Function("branch_outputs", inputs, [*si, factors, ca.vertcat(L, T, F)])


#: kernels by (model id, what, tau0, compiled); each entry keeps its model alive, so an
#: id is never reused by another model while its kernel is cached
_KERNELS: dict[tuple[int, str, float, bool], tuple[Model, ca.Function]] = {}


def cached_kernel(model: Model, tau0: float, compile: bool, what: str = "residual") -> ca.Function:
    """:func:`branch_kernel` (``what = "residual"``) or :func:`branch_outputs`
    (``"outputs"``, never compiled), built (and compiled) once per model object."""
    key = (id(model), what, float(tau0), bool(compile))
    if key not in _KERNELS:
        if what == "outputs":
            fn = branch_outputs(model, tau0)
        else:
            fn = branch_kernel(model, tau0)
            if compile:
                from .ocp.native import compile_function

                fn = compile_function(fn)
        _KERNELS[key] = (model, fn)
    return _KERNELS[key][1]


def _numpy_openblas() -> tuple[Callable, Callable] | None:
    """``(get, set)`` of the thread count of the OpenBLAS bundled with NumPy, if found."""
    folder = Path(np.__file__).parent.parent / "numpy.libs"
    names = [("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_")]
    names += [("openblas_get_num_threads", "openblas_set_num_threads")]
    for lib in sorted(folder.glob("*openblas*.so*")):
        try:
            handle = ctypes.CDLL(str(lib))
        except OSError:
            continue
        for get, put in names:
            if hasattr(handle, get) and hasattr(handle, put):
                return getattr(handle, get), getattr(handle, put)
    return None


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run NumPy's linear algebra on one thread inside the block.

    The continuation solves and diagonalises many small dense matrices (10 to 120
    rows); OpenBLAS's threads do not speed those up, and on a loaded machine their
    spinning made a 109-row solve 400 times slower (48 ms instead of 0.11 ms CPU).
    """
    blas = _numpy_openblas()
    if blas is None:
        yield
        return
    get, put = blas
    before = int(get())
    put(1)
    try:
        yield
    finally:
        put(before)
