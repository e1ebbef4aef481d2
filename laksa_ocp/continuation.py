"""Equilibrium branches by pseudo-arclength continuation, with stability and bifurcations.

A branch is the curve of equilibria ``g(tau0, y, u(lam), p(lam)) = 0`` of a model as one
scalar ``lam`` varies: a parameter (``environment.wind_speed``), a control held at a
value (``power_ratio``), or a homotopy between two parameter sets (``lam`` from 0 to 1);
see :mod:`laksa_ocp.branch_path` for the path and its compiled residual.

Algorithm (Keller's pseudo-arclength method):

* unknowns ``x = (y, s)`` with ``s = lam / lam_scale`` (the parameter range scaled to
  1, the states in the model's dimensionless units);
* tangent ``t`` from ``[g_y g_s; t_prev^T] t = [0; 1]``, normalised;
* predictor ``x + h t``, corrector Newton on ``[g; t^T (x - x_pred)] = 0`` with the exact
  Jacobian ``[g_y g_s]`` (CasADi AD; the parameter column is the exact derivative, as
  the parameters are symbolic in the model);
* adaptive step: a step is rejected (and halved) when the corrector fails or the
  tangent turns by more than ``max_angle``; it grows when the corrector converges in
  few iterations;
* eigenvalues of ``g_y`` at every point;
* detection between consecutive points and refinement by Brent's method on the
  arclength of that step (each trial point corrected onto the branch):

  - **fold**: the tangent's parameter component changes sign;
  - **Hopf**: a complex pair crosses the imaginary axis (its real part changes sign);
  - **branch point**: a real eigenvalue crosses zero without a fold (branch switching
    is not attempted);
  - **corner**: the parameter turns back without a zero eigenvalue, across a switch of
    the model (stall clamp, slack rule...) where the equations are not smooth.

  A refined Hopf or branch point whose critical eigenvalue is not on the imaginary axis
  (the sign change was a jump of the eigenvalue tracking or a switch of the model) is
  discarded and counted in ``stats["discarded_detections"]``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from .branch_path import BranchPath, cached_kernel, single_threaded_blas
from .branch_results import Bifurcation, Branch, physical_issues
from .exceptions import ConvergenceError
from .model import Model
from .options import check, option


@dataclass(frozen=True)
class BranchOptions:
    """Settings of the continuation.

    Steps are measured in the scaled arclength: the parameter range ``|stop - start|``
    counts as 1, the states in the model's dimensionless units.

    Attributes
    ----------
    initial_step
        First step.
    min_step
        The branch stops (keeping its points) when a step below this fails.
    max_step
        Largest step.
    max_points
        Largest number of continuation steps.
    tol
        Corrector converged when ``|g|_inf <= tol`` (the residual of
        :class:`~laksa_ocp.trim.TrimOptions`).
    stall_accept
        A corrector whose update has stalled (below ``1e-13`` relative) is accepted when
        ``|g|_inf`` is below this (round-off floor of an ill-conditioned mass matrix).
    max_corrector_iterations
        Newton iterations per corrector before the step is rejected.
    target_iterations
        The step grows by ``growth`` when the corrector needs fewer iterations, and
        shrinks by ``1/growth`` when it needs more than twice as many.
    growth
        Step growth factor (> 1).
    max_angle
        Largest angle between consecutive tangents, degrees (a larger turn rejects the
        step: it guards against jumping to another branch).
    detect
        Bifurcation kinds detected: any of ``"fold"``, ``"hopf"``, ``"branch_point"``.
    refine
        Locate the detected bifurcations (Brent's method) to ``refine_tol``.
    refine_tol
        Tolerance of the refinement, in scaled arclength.
    imag_tol
        Eigenvalues with ``|Im| <= imag_tol max(1, |lambda|_max)`` count as real (the
        round-off of a nearly defective pair of real eigenvalues is about
        ``sqrt(eps) |A|``).
    crossing_tol
        A refined Hopf point is kept only if its critical eigenvalue has
        ``|Re| <= crossing_tol max(1, |lambda|)`` (otherwise the sign change was a jump
        of the eigenvalue tracking, not a crossing); likewise a refined fold or branch
        point needs a real eigenvalue that small.
    compile
        Compile the residual and Jacobian kernel to C (cached on disk).
    tau0
        Time at which the right-hand side is evaluated.
    """

    initial_step: float = option(0.01, minimum=0.0, positive=True)
    min_step: float = option(1e-7, minimum=0.0, positive=True)
    max_step: float = option(0.05, minimum=0.0, positive=True)
    max_points: int = option(2000, minimum=1)
    tol: float = option(1e-11, minimum=0.0, positive=True)
    stall_accept: float = option(1e-8, minimum=0.0, positive=True)
    max_corrector_iterations: int = option(10, minimum=1)
    target_iterations: int = option(3, minimum=1)
    growth: float = option(1.5, minimum=1.0, positive=True)
    max_angle: float = option(15.0, minimum=0.0, positive=True, unit="deg")
    detect: tuple[str, ...] = ("fold", "hopf", "branch_point")
    refine: bool = True
    refine_tol: float = option(1e-12, minimum=0.0, positive=True)
    imag_tol: float = option(1e-6, minimum=0.0)
    crossing_tol: float = option(1e-6, minimum=0.0, positive=True)
    compile: bool = True
    tau0: float = 0.0

    def __post_init__(self) -> None:
        check(self)
        relations = [
            ("min_step", self.min_step <= self.initial_step),
            ("max_step", self.max_step >= self.initial_step),
            ("stall_accept", self.stall_accept >= self.tol),
            ("max_angle", self.max_angle < 90),
        ]
        for name, ok in relations:
            if not ok:
                raise ValueError(
                    f"BranchOptions.{name} = {getattr(self, name)!r} is out of range "
                    "(min_step <= initial_step <= max_step, stall_accept >= tol, max_angle < 90)"
                )
        bad = [k for k in self.detect if k not in BIFURCATION_KINDS]
        if bad:
            raise ValueError(f"BranchOptions.detect: unknown kind(s) {bad}; allowed: {BIFURCATION_KINDS}")


BIFURCATION_KINDS = ("fold", "hopf", "branch_point")


def sorted_eigenvalues(A: np.ndarray) -> np.ndarray:
    """Eigenvalues sorted by real part (then imaginary part), descending."""
    lam = np.linalg.eigvals(A)
    return lam[np.lexsort((-lam.imag, -lam.real))]


@dataclass
class _Point:
    x: np.ndarray  # (y, s)
    tangent: np.ndarray
    eig: np.ndarray
    iterations: int
    kind: str = "regular"


@dataclass
class _Run:
    points: list[_Point] = field(default_factory=list)
    events: list[tuple[int, Bifurcation]] = field(default_factory=list)
    status: str = "completed"
    message: str = ""
    rejected: int = 0
    corrector_iterations: int = 0
    discarded: int = 0
    reversed: bool = False


class Continuation:
    """Pseudo-arclength continuation of the equilibria of ``model`` along ``path``.

    Parameters
    ----------
    model
        The model.
    path
        What ``lam`` drives (:func:`parameter_path`, :func:`homotopy_path`).
    lam_scale
        ``lam`` per unit of scaled arclength (the branch's parameter range).
    options
        Settings.
    """

    def __init__(self, model: Model, path: BranchPath, lam_scale: float, options: BranchOptions):
        if not lam_scale > 0:
            raise ValueError("lam_scale must be positive")
        self.model, self.path, self.scale, self.o = model, path, float(lam_scale), options
        self.n = model.n_states
        self.kernel = cached_kernel(model, options.tau0, options.compile)
        self._args = (path.p0, path.dp, path.u0, path.du)

    # -- evaluation ------------------------------------------------------------------
    def evaluate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual ``g`` and Jacobian ``[g_y g_s]`` at ``x = (y, s)``."""
        g, J = self.kernel(x[: self.n], x[self.n] * self.scale, *self._args)
        J = np.array(J)
        J[:, self.n] *= self.scale
        return np.asarray(g).ravel(), J

    def correct(self, x_pred: np.ndarray, border: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
        """Newton on ``[g(x); border . (x - x_pred)] = 0``.

        Returns the point, the iterations and the Jacobian there.

        Raises
        ------
        ConvergenceError
            When the iteration diverges, stalls above ``stall_accept`` or runs out of
            iterations (``last_iterate`` holds the last point).
        """
        o = self.o
        x = x_pred.copy()
        prev = math.inf
        for it in range(o.max_corrector_iterations + 1):
            g, J = self.evaluate(x)
            r = float(np.max(np.abs(g))) if g.size else 0.0
            if not (math.isfinite(r) and np.all(np.isfinite(J))):
                raise ConvergenceError("non-finite residual or Jacobian in the corrector", last_iterate=x)
            if r <= o.tol:
                return x, it, J
            if it == o.max_corrector_iterations or (it >= 2 and r > 2.0 * prev):
                break
            M = np.vstack([J, border])
            rhs = -np.concatenate([g, [border @ (x - x_pred)]])
            try:
                dx = np.linalg.solve(M, rhs)
            except np.linalg.LinAlgError:
                raise ConvergenceError("singular bordered Jacobian", last_iterate=x) from None
            x = x + dx
            prev = r
            if np.max(np.abs(dx)) <= 1e-13 * (1.0 + np.max(np.abs(x))):
                g, J = self.evaluate(x)
                r = float(np.max(np.abs(g)))
                if r <= o.stall_accept:
                    return x, it + 1, J
                break
        raise ConvergenceError(f"corrector did not converge (|g|_inf = {r:.3e})", last_iterate=x)

    def tangent(self, J: np.ndarray, border: np.ndarray) -> np.ndarray:
        """Unit tangent ``t`` with ``J t = 0`` and ``border . t > 0``."""
        M = np.vstack([J, border])
        rhs = np.zeros(self.n + 1)
        rhs[-1] = 1.0
        t = np.linalg.solve(M, rhs)
        return t / np.linalg.norm(t)

    def fold_function(self, J: np.ndarray, border: np.ndarray) -> float:
        """Parameter component of the (unnormalised) tangent of border ``border``."""
        M = np.vstack([J, border])
        rhs = np.zeros(self.n + 1)
        rhs[-1] = 1.0
        return float(np.linalg.solve(M, rhs)[-1])

    def point_at(self, s: float, y_guess: np.ndarray) -> _Point:
        """Equilibrium at fixed ``s`` (natural-parameter Newton) from ``y_guess``."""
        e = np.zeros(self.n + 1)
        e[-1] = 1.0
        x, it, J = self.correct(np.append(y_guess, s), e)
        return _Point(x, self.tangent(J, e), sorted_eigenvalues(J[:, : self.n]), it)

    # -- the march -------------------------------------------------------------------
    def run(self, start: _Point, direction: float, s_bounds: tuple[float, float]) -> _Run:
        """March from ``start`` with the parameter initially moving along ``direction``
        (+1 or -1) until ``s`` leaves ``s_bounds`` (the last point lands on the bound),
        the step becomes too small, or ``max_points`` steps are taken.

        The status is ``"completed"`` when the branch leaves through the bound it was
        heading for, ``"turned_back"`` when it leaves through the other one (after a
        fold), ``"step_too_small"`` or ``"max_points"``."""
        o = self.o
        lo, hi = s_bounds
        target = hi if direction > 0 else lo
        run = _Run(points=[start])
        e = np.zeros(self.n + 1)
        e[-1] = direction
        # orient the starting tangent along the requested parameter direction
        start.tangent = self.tangent(self.evaluate(start.x)[1], e)
        h = o.initial_step
        while len(run.points) <= o.max_points:
            a = run.points[-1]
            try:
                xb, it, J = self.correct(a.x + h * a.tangent, a.tangent)
                tb = self.tangent(J, a.tangent)
                ok = np.degrees(np.arccos(np.clip(a.tangent @ tb, -1.0, 1.0))) <= o.max_angle
                ok = ok and np.linalg.norm(xb - a.x) <= 2.0 * h
            except (ConvergenceError, np.linalg.LinAlgError):
                ok = False
            if not ok:
                run.rejected += 1
                h *= 0.5
                if h < o.min_step:
                    run.status = "step_too_small"
                    s = a.x[-1] * self.scale
                    run.message = (
                        f"the step fell below {o.min_step:g} at {self.path.name} = {s:.8g} "
                        f"{self.path.unit}: the corrector fails there (a singular point or the "
                        "end of the model's validity)"
                    )
                    return run
                continue
            run.corrector_iterations += it
            sb = xb[-1]
            if sb > hi or sb < lo:
                bound = hi if sb > hi else lo
                landed = self._land(a, h, bound)
                if landed is not None:
                    b = landed
                    self._detect(run, a, b, h=None)
                    run.points.append(b)
                    where = f"{self.path.name} = {bound * self.scale:.8g} {self.path.unit}"
                    if bound == target:
                        run.status, run.message = "completed", f"reached {where}"
                    else:
                        run.status = "turned_back"
                        run.message = f"turned back (at a fold or corner) and left the range at {where}"
                    return run
                h *= 0.5
                run.rejected += 1
                continue
            b = _Point(xb, tb, sorted_eigenvalues(J[:, : self.n]), it)
            self._detect(run, a, b, h=h)
            run.points.append(b)
            if it <= o.target_iterations - 1:
                h = min(o.max_step, h * o.growth)
            elif it > 2 * o.target_iterations:
                h = max(o.min_step, h / o.growth)
        run.status = "max_points"
        run.message = f"stopped after {o.max_points} steps before leaving the parameter range"
        return run

    def _land(self, a: _Point, h: float, bound: float) -> _Point | None:
        """The point at ``s = bound`` after ``a`` (the step ``h`` overshot it)."""
        ds = h * a.tangent[-1]
        frac = (bound - a.x[-1]) / ds if ds != 0 else 0.0
        guess = a.x[: self.n] + frac * h * a.tangent[: self.n]
        try:
            b = self.point_at(bound, guess)
        except (ConvergenceError, np.linalg.LinAlgError):
            return None
        b.tangent = self.tangent(self.evaluate(b.x)[1], a.tangent)
        return b

    # -- bifurcations ----------------------------------------------------------------
    def _detect(self, run: _Run, a: _Point, b: _Point, h: float | None) -> None:
        """Detect (and refine) the bifurcations between consecutive points ``a``, ``b``.
        ``h`` is the arclength step that produced ``b`` (``None`` for a landing step,
        refined along the straight segment from ``a`` to ``b``)."""
        o = self.o
        found: list[Bifurcation] = []
        fold = a.tangent[-1] * b.tangent[-1] < 0
        if "fold" in o.detect and fold:
            found.append(self._locate(a, b, h, "fold", None))
        if "hopf" in o.detect:
            for la, lb in _crossing_pairs(a.eig, b.eig, o.imag_tol):
                found.append(self._locate(a, b, h, "hopf", (la, lb)))
        if "branch_point" in o.detect and not fold:
            if _real_sign(a.eig, o.imag_tol) != _real_sign(b.eig, o.imag_tol):
                found.append(self._locate(a, b, h, "branch_point", None))
        index = len(run.points)
        for bif in sorted(found, key=lambda f: f.arclength):
            if not self._confirmed(bif):
                if bif.kind != "fold":
                    run.discarded += 1
                    continue
                bif.kind = "corner"  # the parameter turns back without a zero eigenvalue
            run.events.append((index, bif))

    def _confirmed(self, bif: Bifurcation) -> bool:
        """Whether a refined point has its critical eigenvalue on the imaginary axis
        (Hopf) or at zero (fold, branch point)."""
        ev = bif.eigenvalue
        if bif.kind == "hopf":
            return abs(ev.real) <= self.o.crossing_tol * max(1.0, abs(ev))
        return abs(ev) <= self.o.crossing_tol * max(1.0, float(np.max(np.abs(bif.eigenvalues))))

    def _trial(
        self, a: _Point, b: _Point, h: float | None
    ) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
        """Point at fraction ``f`` of the step from ``a`` to ``b``, corrected onto the branch."""
        if h is not None:
            t = a.tangent

            def at(f: float):
                x, _, J = self.correct(a.x + f * h * t, t)
                return x, J

            return at
        d = b.x - a.x
        nd = d / np.linalg.norm(d)

        def at_line(f: float):
            x, _, J = self.correct(a.x + f * d, nd)
            return x, J

        return at_line

    def _locate(self, a: _Point, b: _Point, h: float | None, kind: str, pair) -> Bifurcation:
        """Refine a bifurcation between ``a`` and ``b``; when even the interpolated point
        cannot be corrected, report it at the nearer end point (not refined)."""
        try:
            return self._refine(a, b, h, kind, pair)
        except (ConvergenceError, np.linalg.LinAlgError):
            f = 1.0 if kind == "hopf" else 0.0
            end = b if f else a
            step = h if h is not None else float(np.linalg.norm(b.x - a.x))
            return self._bifurcation(kind, end.x, self.evaluate(end.x)[1], pair, f, False, f * step)

    def _refine(self, a: _Point, b: _Point, h: float | None, kind: str, pair) -> Bifurcation:
        """Refine a bifurcation between ``a`` and ``b`` (Brent's method on the step)."""
        o = self.o
        at = self._trial(a, b, h)
        border = a.tangent
        step = h if h is not None else float(np.linalg.norm(b.x - a.x))

        def state(f: float) -> tuple[np.ndarray, np.ndarray]:
            if f in (0.0, 1.0):
                x = a.x if f == 0.0 else b.x
                return x, self.evaluate(x)[1]
            return at(f)

        def psi(f: float) -> float:
            return _test_function(kind, state(f)[1], border, f, pair, o.imag_tol, self)

        refined = False
        if o.refine:
            try:
                f_star = brentq(psi, 0.0, 1.0, xtol=max(o.refine_tol / step, 1e-15), maxiter=80)
                x, J = state(f_star)
                refined = True
            except (ValueError, ConvergenceError, np.linalg.LinAlgError, RuntimeError):
                pass
        if not refined:  # linear interpolation of the test function between a and b
            pa, pb = psi(0.0), psi(1.0)
            f_star = pa / (pa - pb) if pa != pb else 0.5
            x, J = state(f_star)
        return self._bifurcation(kind, x, J, pair, f_star, refined, f_star * step)

    def _bifurcation(self, kind, x, J, pair, f_star, refined, arclength) -> Bifurcation:
        """The :class:`Bifurcation` of ``kind`` at ``x`` (Jacobian ``J``)."""
        A = J[:, : self.n]
        lam_all, vecs = np.linalg.eig(A)
        if kind == "hopf":
            target = pair[0] + f_star * (pair[1] - pair[0])
            k = int(np.argmin(np.abs(lam_all - target) + np.where(lam_all.imag > 0, 0.0, np.inf)))
        else:
            k = int(np.argmin(np.abs(lam_all)))
        T = self.model.reference_scales(self.path.parameters(x[-1] * self.scale))[1]
        ev = complex(lam_all[k])
        vec = vecs[:, k] / vecs[np.argmax(np.abs(vecs[:, k])), k]
        return Bifurcation(
            kind=kind,
            value=float(x[-1] * self.scale),
            y=x[: self.n].copy(),
            eigenvalue=ev,
            time_scale=T,
            eigenvector=vec,
            eigenvalues=sorted_eigenvalues(A),
            refined=refined,
            arclength=arclength,
        )


def _imag_threshold(eig: np.ndarray, imag_tol: float) -> float:
    return imag_tol * max(1.0, float(np.max(np.abs(eig)))) if eig.size else imag_tol


def _real_sign(eig: np.ndarray, imag_tol: float) -> int:
    """Sign of ``det A`` from its eigenvalues (complex pairs count positive)."""
    real = eig[np.abs(eig.imag) <= _imag_threshold(eig, imag_tol)].real
    return int(np.prod(np.sign(real))) if real.size else 1


def _crossing_pairs(ea: np.ndarray, eb: np.ndarray, imag_tol: float) -> list[tuple[complex, complex]]:
    """Complex eigenvalues (upper half-plane) of ``eb`` whose nearest eigenvalue of ``ea``
    is complex too, with a real part of the other sign: the pairs that crossed the
    imaginary axis (a pair born from two real eigenvalues is not one)."""
    out = []
    ta, tb = _imag_threshold(ea, imag_tol), _imag_threshold(eb, imag_tol)
    for lb in eb[eb.imag > tb]:
        la = ea[np.argmin(np.abs(ea - lb))]
        if la.imag > ta and la.real * lb.real < 0:
            out.append((complex(la), complex(lb)))
    return out


def _test_function(kind, J, border, f, pair, imag_tol, cont: Continuation) -> float:
    """The function whose sign change marks a bifurcation of ``kind`` (see
    :meth:`Continuation._detect`)."""
    if kind == "fold":
        return cont.fold_function(J, border)
    lam = np.linalg.eigvals(J[:, : cont.n])
    if kind == "hopf":
        target = pair[0] + f * (pair[1] - pair[0])
        upper = lam[lam.imag > _imag_threshold(lam, imag_tol)]
        if upper.size == 0:
            return float(target.real)
        return float(upper[np.argmin(np.abs(upper - target))].real)
    real = lam[np.abs(lam.imag) <= _imag_threshold(lam, imag_tol)].real
    if real.size == 0:
        return 1.0
    return float(np.prod(np.sign(real)) * np.min(np.abs(real)))


def continue_equilibria(
    model: Model,
    path: BranchPath,
    start: float,
    stop: float,
    y0: np.ndarray,
    *,
    origin: float | None = None,
    options: BranchOptions | None = None,
    meta: dict | None = None,
) -> Branch:
    """The branch of equilibria through ``y0`` for ``lam`` from ``start`` to ``stop``.

    Parameters
    ----------
    model
        The model.
    path
        What ``lam`` drives.
    start, stop
        Range of ``lam`` (SI); the branch runs from ``start`` towards ``stop`` and ends
        where it leaves the range (or after ``max_points`` steps).
    y0
        An equilibrium (or a close guess) at ``lam = origin``.
    origin
        Value of ``lam`` at ``y0`` (default ``start``). Inside the range (or at
        ``stop``), the branch is continued from it to both ends and joined; outside, it
        is first continued (not recorded) to ``start``.
    options
        Settings.
    meta
        Free metadata stored in the result.

    Returns
    -------
    Branch
        The points in branch order, with their eigenvalues, outputs (SI), physical
        checks and the refined bifurcations; ``status`` says how it ended. A branch
        that stops early keeps its points.

    Raises
    ------
    ConvergenceError
        If no equilibrium is found at ``origin`` from ``y0``, or the branch through it
        never reaches ``start``.
    """
    with single_threaded_blas():
        return _continue(model, path, start, stop, y0, origin, options or BranchOptions(), meta)


def _continue(model, path, start, stop, y0, origin, o: BranchOptions, meta) -> Branch:
    if start == stop:
        raise ValueError("start and stop must differ")
    origin = start if origin is None else float(origin)
    scale = abs(stop - start)
    cont = Continuation(model, path, scale, o)
    cpu0 = time.process_time()
    s0, s1, so = start / scale, stop / scale, origin / scale
    lo, hi = min(s0, s1), max(s0, s1)
    toward = 1.0 if s1 > s0 else -1.0
    try:
        first = cont.point_at(so, np.asarray(y0, float))
    except (ConvergenceError, np.linalg.LinAlgError) as exc:
        raise ConvergenceError(
            f"no equilibrium at {path.name} = {origin:g} {path.unit} from the given state: {exc}",
            last_iterate=getattr(exc, "last_iterate", None),
        ) from None
    runs: list[_Run]
    if so == s1:  # at the stop: continue back to the start and reverse
        runs = [_reverse(cont.run(first, -toward, (lo, hi)))]
    elif lo < so < hi:
        back = cont.run(first, -toward, (lo, hi))
        first_fwd = _Point(first.x.copy(), first.tangent.copy(), first.eig, first.iterations)
        fwd = cont.run(first_fwd, toward, (lo, hi))
        runs = [_reverse(back), fwd]
    else:
        if so != s0:
            lead = cont.run(first, 1.0 if s0 > so else -1.0, (min(so, s0), max(so, s0)))
            end = lead.points[-1]
            if abs(end.x[-1] - s0) > 1e-12 * max(1.0, abs(s0)):
                raise ConvergenceError(
                    f"the branch through {path.name} = {origin:g} {path.unit} does not reach "
                    f"{start:g} {path.unit}: {lead.message}",
                    last_iterate=end.x,
                )
            first = _Point(end.x.copy(), end.tangent, end.eig, end.iterations)
        runs = [cont.run(first, toward, (lo, hi))]
    branch = _assemble(model, path, cont, runs, o)
    branch.stats["cpu_s"] = time.process_time() - cpu0
    branch.meta.update(meta or {})
    branch.meta.update({"start": start, "stop": stop, "origin": origin})
    return branch


def _reverse(run: _Run) -> _Run:
    """A run traversed backwards (its events re-indexed, tangents flipped)."""
    n = len(run.points)
    pts = [_Point(p.x, -p.tangent, p.eig, p.iterations, p.kind) for p in reversed(run.points)]
    events = [(n - i, bif) for i, bif in reversed(run.events)]
    return _Run(
        pts, events, run.status, run.message, run.rejected, run.corrector_iterations, run.discarded, True
    )


def _assemble(
    model: Model, path: BranchPath, cont: Continuation, runs: Sequence[_Run], o: BranchOptions
) -> Branch:
    """Join runs (the second starts where the first ends) into a :class:`Branch` with
    the bifurcation points inserted in order."""
    rows: list[tuple[np.ndarray, np.ndarray, str, Bifurcation | None]] = []
    bifs: list[Bifurcation] = []
    for r_i, run in enumerate(runs):
        skip_first = r_i > 0
        events = dict()
        for idx, bif in run.events:
            events.setdefault(idx, []).append(bif)
        for i, pt in enumerate(run.points):
            for bif in events.get(i, []):
                bifs.append(bif)
                rows.append((np.append(bif.y, bif.value / cont.scale), bif.eigenvalues, bif.kind, bif))
            if skip_first and i == 0:
                continue
            rows.append((pt.x, pt.eig, pt.kind, None))
    n = model.n_states
    lam = np.array([r[0][-1] * cont.scale for r in rows])
    Y = np.array([r[0][:n] for r in rows])
    E = np.array([r[1] for r in rows])
    kinds = [r[2] for r in rows]
    N = len(rows)
    P = path
    vals = cached_kernel(model, o.tau0, False, "outputs").map(N)(Y.T, lam[None, :], P.p0, P.dp, P.u0, P.du)
    vals = [np.asarray(v) for v in vals]
    outputs = {}
    for v, arr in zip(model.outputs, vals, strict=False):
        outputs[v.name] = arr[0] if v.size == 1 else arr.T
    state_factor = vals[-2].T
    T = vals[-1][1]
    checks = [physical_issues({k: outputs[k][i] for k in outputs}, Y[i]) for i in range(N)]
    issues, possible = [c[0] for c in checks], [c[1] for c in checks]
    for bif in bifs:
        bif.index = next(i for i, r in enumerate(rows) if r[3] is bif)
    last = runs[-1]
    status = last.status
    message = last.message
    if len(runs) == 1 and runs[0].reversed and status == "completed":
        message = f"{message} (continued from the stop)"
    if len(runs) == 2 and runs[0].status != "completed":
        status, message = (
            runs[0].status,
            f"{runs[0].message} (towards the start); {last.message} (towards the stop)",
        )
    return Branch(
        parameter=path.name,
        unit=path.unit,
        values=lam,
        y=Y,
        state_names=model.state_names,
        state_units=[v.unit for v in model.states],
        state_factors=state_factor,
        eigenvalues=E,
        time_scale=T,
        kinds=kinds,
        outputs=outputs,
        output_units={v.name: v.unit for v in model.outputs},
        issues=issues,
        possible=possible,
        bifurcations=bifs,
        status=status,
        message=message,
        stats={
            "points": len(rows),
            "rejected_steps": sum(r.rejected for r in runs),
            "corrector_iterations": sum(r.corrector_iterations for r in runs),
            "discarded_detections": sum(r.discarded for r in runs),
        },
        meta={"model": model.name},
    )
