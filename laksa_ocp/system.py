"""A model closed by a control law: the object every analysis integrates.

The closed-loop state is ``x = [y; z]`` (model states in LAKSA order, then the law's
states) and its derivative ``dx/dtau = f(tau, x, p)``.

:meth:`System.kernels` holds the functions the integrators and the post-processing call
in their hot loops, compiled to C (:mod:`laksa_ocp.native`) or interpreted:

* the integrator's right-hand side in a shifted, scaled segment time,
  ``dx/ds = length * f(start + length * s, x, p)`` with parameters
  ``[start, length, p]`` (one integrator serves every segment of a run);
* every signal of a trajectory in one column, ``[u; vec(output_1); ...]``, evaluated
  for all output points in one batched call;
* the ``altitude`` output alone (the ground-contact check reads nothing else).

The compiled functions are built with CasADi's common-subexpression elimination
(``cse``): the same operations on the same operands, so bit-for-bit the same results,
with about a quarter fewer instructions to compile and run.

The compiled right-hand side is given to CVODES with a forward finite-difference
Jacobian for its Newton matrix (measured on the KiteSurf pull-up, 15001 output points:
9 ms against 22 ms with a compiled exact Jacobian, which also takes 40 s to compile at
``-O0``, and 70 ms interpreted; the trajectories agree to 1e-8 at ``rtol = 1e-8``).
CasADi's own ``jit`` option of the integrator ran as fast (7 ms) but compiled every
derived function anew in each process (150 s), with no cache.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from .laws.base import ControlLaw, LawContext, LawExpressions
from .laws.open_loop import ConstantControls
from .model import Model
from .native import BatchedFunction, compilation_enabled, compile_group

#: common subexpressions merged in the compiled functions: the same operations on the
#: same operands, so the same numbers, with a quarter fewer instructions on the KiteSurf
#: right-hand side (7566 -> 5884) and outputs (9438 -> 7089)
_CSE = {"cse": True}


def scatter_table(
    table: np.ndarray, out: np.ndarray, base: np.ndarray, step: np.ndarray, scale: np.ndarray
) -> None:
    """``out.flat[base[i] + k * step[i]] = table[k, i] * scale[i]`` (the layout of
    :meth:`SystemKernels.signals_into`, for a table computed beforehand)."""
    flat = out.reshape(-1)
    n = table.shape[0]
    for i in range(table.shape[1] if n else 0):
        b, st = int(base[i]), int(step[i])
        np.multiply(table[:, i], scale[i], out=flat[b : b + (n - 1) * st + 1 : st])


@dataclass(frozen=True, eq=False)
class SystemKernels:
    """The hot functions of a closed-loop system (see the module notes).

    Attributes
    ----------
    compiled
        Whether they run as compiled C.
    dae
        Integrator oracle ``(t, x, z, p, u) -> (ode, alg, quad, zero)`` with
        ``p = [start, length, model parameters]`` and ``ode = length * f(start + length * t,
        x, p)``: a compiled function (finite-difference Jacobian) or, interpreted, the
        symbolic ``dae`` dictionary (exact AD Jacobian).
    signals
        ``Function(tau, x, p) -> [u; vec(output_1); ...; vec(output_m)]`` (dense).
    altitude
        ``Function(tau, x, p) -> altitude``, or ``None`` when the model has no such output.
    loops
        The compiled C loops over points of ``signals`` and ``altitude`` (empty when
        interpreted: then CasADi's ``map``).
    """

    compiled: bool
    dae: ca.Function | dict
    signals: ca.Function
    altitude: ca.Function | None
    loops: dict[str, BatchedFunction] = field(default_factory=dict)
    #: integrators built on ``dae`` (kept by :func:`laksa_ocp.simulate.simulate`)
    integrators: dict = field(default_factory=dict)

    def signal_table(self, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
        """All signals at the points ``tau`` (``X``: one state per row), one batched
        call: array ``(len(tau), n_signals)``."""
        return self._batched(self.signals, tau, X, p)

    def signals_into(
        self,
        tau: np.ndarray,
        X: np.ndarray,
        p: np.ndarray,
        out: np.ndarray,
        base: np.ndarray,
        step: np.ndarray,
        scale: np.ndarray,
    ) -> None:
        """All signals at the points ``tau``, component ``i`` of point ``k`` times
        ``scale[i]`` written to ``out.flat[base[i] + k * step[i]]``: one compiled pass
        (no intermediate table) or, interpreted, from :meth:`signal_table`."""
        loop = self.loops.get(self.signals.name())
        if loop is not None:
            loop.scatter(len(tau), (tau, X, p), out, base, step, scale)
            return
        scatter_table(self.signal_table(tau, X, p), out, base, step, scale)

    def altitudes(self, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``altitude`` (dimensionless) at the points ``tau`` (``X``: one state per row)."""
        if self.altitude is None:
            raise ValueError("the model has no output 'altitude'")
        return self._batched(self.altitude, tau, X, p)[:, 0]

    def _batched(self, fn: ca.Function, tau: np.ndarray, X: np.ndarray, p: np.ndarray) -> np.ndarray:
        nt = len(tau)
        loop = self.loops.get(fn.name())
        if loop is not None:
            return loop(nt, tau, X, p)
        mapped = fn.map(f"{fn.name()}_map", "serial", nt, [2], [])
        out = mapped(np.reshape(tau, (1, nt)), np.asarray(X, float).T, np.asarray(p, float))
        return np.asarray(out).T.reshape(nt, -1)


@dataclass(frozen=True)
class System:
    """A :class:`Model` with a :class:`ControlLaw` applied.

    Attributes
    ----------
    model
        The open-loop model.
    law
        The control law (default: nominal constant controls).
    """

    model: Model
    law: ControlLaw = ConstantControls()

    @property
    def state_names(self) -> list[str]:
        return self.model.state_names + list(self.law.state_names)

    @property
    def n_states(self) -> int:
        return self.model.n_states + len(self.law.state_names)

    @cached_property
    def _functions(self) -> dict[str, ca.Function]:
        m = self.model
        tau = ca.SX.sym("tau")
        x = ca.SX.sym("x", self.n_states)
        p = ca.SX.sym("p", m.n_parameters)
        y, z = x[: m.n_states], x[m.n_states :]
        expr = self.law.build(LawContext(m, tau, y, z, p))
        ydot = m.ode(tau, y, expr.u, p)
        xdot = ca.vertcat(ydot, expr.zdot)
        args, names = [tau, x, p], ["tau", "x", "p"]
        outs = m.output_function(tau, y, expr.u, p)
        outs = outs if isinstance(outs, (list, tuple)) else [outs]
        return {
            "rhs": ca.Function("rhs", args, [xdot], names, ["xdot"]),
            "controls": ca.Function("controls", args, [expr.u], names, ["u"]),
            "outputs": ca.Function("outputs", args, list(outs), names, m.output_names),
        }

    @cached_property
    def _kernel_cache(self) -> dict[bool, SystemKernels]:
        return {}

    def kernels(self, compiled: bool | None = None) -> SystemKernels:
        """The integrator, signal and altitude functions (see :class:`SystemKernels`).

        Parameters
        ----------
        compiled
            ``True``: compiled C (falls back to the interpreter, with a notice, where no
            compiler is found); ``False``: CasADi's interpreter; ``None`` (default):
            compiled unless ``$LAKSA_OCP_COMPILE`` turns compilation off.
        """
        want = compilation_enabled() if compiled is None else bool(compiled)
        cache = self._kernel_cache
        if want not in cache:
            cache[want] = self._build_kernels(want)
        return cache[want]

    def _build_kernels(self, compiled: bool) -> SystemKernels:
        return build_kernels(self.model, self.law.build, len(self.law.state_names), 0, compiled, "system")

    @property
    def rhs(self) -> ca.Function:
        """``Function(tau, x, p) -> xdot``."""
        return self._functions["rhs"]

    @property
    def controls(self) -> ca.Function:
        """``Function(tau, x, p) -> u`` (dimensionless controls the law applies)."""
        return self._functions["controls"]

    @property
    def outputs(self) -> ca.Function:
        """``Function(tau, x, p) -> model outputs`` (dimensionless)."""
        return self._functions["outputs"]

    def evaluate_rhs(self, tau: float, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Numeric ``dx/dtau``."""
        return np.asarray(self.rhs(tau, x, p)).ravel()


def build_kernels(
    model: Model,
    law: Callable[[LawContext, ca.SX], LawExpressions],
    n_law_states: int,
    n_extra: int,
    compiled: bool,
    label: str,
) -> SystemKernels:
    """:class:`SystemKernels` of ``model`` closed by ``law``.

    Parameters
    ----------
    model
        The model.
    law
        ``law(ctx, q) -> LawExpressions`` (or ``law(ctx)`` when ``n_extra`` is 0).
    n_law_states
        Number of the law's states (appended to the model's).
    n_extra
        Number of extra parameters ``q`` of the law: the kernels' ``p`` is then
        ``[model parameters; q]`` (e.g. the polynomials of one segment of an optimal law).
    compiled
        Compile the group (one shared object, cached on disk).
    label
        Part of the object's name (``<model>_<label>``).
    """
    n, n_p = model.n_states + n_law_states, model.n_parameters
    s, x = ca.SX.sym("t"), ca.SX.sym("x", n)
    start, length, pq = ca.SX.sym("start"), ca.SX.sym("length"), ca.SX.sym("p", n_p + n_extra)
    p, q = pq[:n_p], pq[n_p:]

    # the law is built on a purely symbolic time (laws differentiate their signals by it)
    tau = ca.SX.sym("tau")
    y, z = x[: model.n_states], x[model.n_states :]
    ctx = LawContext(model, tau, y, z, p)
    expr = law(ctx, q) if n_extra else law(ctx)
    u = expr.u
    closed = ca.Function("closed", [tau, x, pq], [ca.vertcat(model.ode(tau, y, u, p), expr.zdot)])
    par = ca.vertcat(start, length, pq)
    ode = length * closed(start + length * s, x, pq)
    outs = model.output_function(tau, y, u, p)
    outs = outs if isinstance(outs, (list, tuple)) else [outs]
    stacked = ca.densify(ca.vertcat(u, *[ca.vec(o) for o in outs]))
    signals = ca.Function("signals", [tau, x, pq], [stacked], ["tau", "x", "p"], ["s"], _CSE)
    altitude = None
    if "altitude" in model.output_names:
        alt = ca.densify(outs[model.output_names.index("altitude")])
        altitude = ca.Function("altitude", [tau, x, pq], [alt], ["tau", "x", "p"], ["altitude"], _CSE)
    dae: ca.Function | dict = {"x": x, "t": s, "p": par, "ode": ode}
    if not compiled:
        return SystemKernels(False, dae, signals, altitude)
    empty = ca.SX(0, 1)
    oracle = ca.Function(
        "dae",
        [s, x, ca.SX.sym("z", 0), par, ca.SX.sym("u", 0)],
        [ode, empty, empty, empty],
        ca.dyn_in()[:5],
        ca.dyn_out()[:4],
        _CSE,
    )
    # two objects: the integrator's right-hand side on its own, so that a large model
    # (whose outputs alone may be too large to compile quickly) still integrates in C
    hot = compile_group([oracle], label=f"{model.name}_{label}_rhs", finite_differences={"dae"}, force=True)
    post = [signals] + ([altitude] if altitude is not None else [])
    built = compile_group(
        post, label=f"{model.name}_{label}_signals", batched={f.name(): [2] for f in post}, force=True
    )
    fns = built.functions
    return SystemKernels(
        hot.compiled or built.compiled,
        hot.functions["dae"] if hot.compiled else dae,
        fns["signals"],
        fns.get("altitude"),
        built.batched,
    )
