"""Settings of an identification (a frozen dataclass, checked on construction)."""

from __future__ import annotations

import math
from dataclasses import dataclass

HESSIANS = ("exact", "gauss-newton", "hybrid", "exact-first")


@dataclass(frozen=True)
class IdentificationOptions:
    """How the output-error least-squares problem is transcribed and solved.

    Attributes
    ----------
    interval
        Target length [s] of a collocation interval: the mesh is every ``q``-th sample
        with ``q = max(1, round(interval / median sample step))``; the states between
        mesh points follow the collocation polynomial. ``None``: every sample is a mesh
        point. Longer intervals make the problem smaller; the model's motion must still
        be resolved (the re-integration check, ``interval_mismatch``, reports it). On
        the KiteSurf steering flight at 50 Hz, 0.1 s changes the estimates of noise-free
        data by less than 0.01 standard deviation from collocating every sample.
    samples_per_interval
        ``q`` given directly (overrides ``interval``).
    degree
        Radau collocation degree (order ``2 degree - 1`` at the mesh points).
    hessian
        ``"exact-first"`` (default): exact on the first window of the growing horizon
        (at most ``exact_max_iter`` iterations, then Gauss-Newton from the same start),
        Gauss-Newton on the later ones, which start from the previous window's fit (on
        the 20 s KiteSurf steering bench: the same estimates to six digits for 22 % less
        CPU than ``"exact"`` throughout).
        ``"exact"``: IPOPT with the exact Hessian of the Lagrangian on every window.
        ``"gauss-newton"``: its Gauss-Newton part ``J_r' J_r`` only (cheaper per
        iteration; reliable only from a start close to the solution, see the module
        notes of :mod:`laksa_ocp.identification`).
        ``"hybrid"``: the objective's Gauss-Newton part with the constraints' exact
        curvature (no cheaper than ``"exact"``: the constraints' part dominates).
    exact_max_iter
        Iterations of the exact Hessian on the first window with ``"exact-first"``
        (KiteSurf's first windows converge in 10-20; the KiteAcrobat example's took 231
        where Gauss-Newton from the same start took 8).
    prior
        Relative standard deviation of the a-priori information on each free parameter,
        centred on its start value (``None``: none). It regularises directions the data
        leave flat, so the solver does not wander along them; with 1.0 (100 % of the
        start value) its weight is negligible wherever the data determine a parameter.
        Standard deviations and identifiability are computed from the data alone.
    relative_bound
        Default bounds of each free parameter: ``start +- relative_bound |start|``,
        within the schema's range (explicit bounds replace them).
    initial_window
        Seconds of data of the first solve of the growing horizon (``None``: the whole
        record at once). Each next solve doubles the window (``window_growth``) and starts
        its new part from a CVODES replay of the recorded controls with the current
        estimate, until the whole record is fitted.
    window_growth
        Factor between consecutive windows (> 1).
    tol
        IPOPT tolerance of the last solve (earlier windows use ``window_tol``).
    window_tol
        IPOPT tolerance of the growing-horizon solves before the last one.
    max_iter
        IPOPT iteration limit per solve.
    compile
        Compile the derivative kernels to C (cached on disk, see
        :mod:`laksa_ocp.ocp.native`).
    threshold
        Relative standard deviation above which a parameter or a combination of
        parameters is reported unidentifiable.
    rank_tolerance
        Singular values below this fraction of the largest count as zero
        (structurally unidentifiable).
    rtol, atol
        CVODES tolerances of the replays that start each window's new part.
    check_rtol, check_atol
        CVODES tolerances of the final re-integration check (the mismatch it reports
        is meaningful well above them; transcription errors that matter are 1e-4 or
        more of the dimensionless state).
    print_level
        IPOPT print level (0: silent).
    """

    interval: float | None = 0.1
    samples_per_interval: int | None = None
    degree: int = 3
    hessian: str = "exact-first"
    exact_max_iter: int = 40
    prior: float | None = 1.0
    relative_bound: float = 10.0
    initial_window: float | None = 2.0
    window_growth: float = 2.0
    tol: float = 1e-8
    window_tol: float = 1e-6
    max_iter: int = 300
    compile: bool = False
    threshold: float = 0.25
    rank_tolerance: float = 1e-9
    rtol: float = 1e-6
    atol: float = 1e-8
    check_rtol: float = 1e-6
    check_atol: float = 1e-8
    print_level: int = 0

    def samples_per_mesh_interval(self, time) -> int:
        """``q`` for sample times ``time`` (see ``interval``)."""
        if self.samples_per_interval is not None:
            return self.samples_per_interval
        if self.interval is None:
            return 1
        import numpy as np

        step = float(np.median(np.diff(np.asarray(time, float))))
        return max(1, int(round(self.interval / step)))

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str) -> None:
            raise ValueError(f"IdentificationOptions.{name} = {getattr(self, name)!r}; allowed: {allowed}")

        if self.interval is not None and not (math.isfinite(self.interval) and self.interval > 0):
            bad("interval", "None or a number of seconds > 0")
        q = self.samples_per_interval
        if q is not None and not (isinstance(q, int) and not isinstance(q, bool) and q >= 1):
            bad("samples_per_interval", "None or an integer >= 1")
        if not (isinstance(self.degree, int) and 1 <= self.degree <= 9):
            bad("degree", "an integer in [1, 9]")
        if self.hessian not in HESSIANS:
            bad("hessian", ", ".join(HESSIANS))
        if self.prior is not None and not (math.isfinite(self.prior) and self.prior > 0):
            bad("prior", "None or a number > 0")
        if not (math.isfinite(self.relative_bound) and self.relative_bound > 0):
            bad("relative_bound", "a number > 0")
        if self.initial_window is not None and not (
            math.isfinite(self.initial_window) and self.initial_window > 0
        ):
            bad("initial_window", "None or a number of seconds > 0")
        if not (math.isfinite(self.window_growth) and self.window_growth > 1):
            bad("window_growth", "a number > 1")
        for name in ("tol", "window_tol", "rtol", "atol", "check_rtol", "check_atol"):
            if not (0 < getattr(self, name) < 1):
                bad(name, "a number in (0, 1)")
        if not (isinstance(self.exact_max_iter, int) and self.exact_max_iter >= 1):
            bad("exact_max_iter", "an integer >= 1")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            bad("max_iter", "an integer >= 1")
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            bad("threshold", "a number > 0")
        if not (0 < self.rank_tolerance < 1):
            bad("rank_tolerance", "a number in (0, 1)")
