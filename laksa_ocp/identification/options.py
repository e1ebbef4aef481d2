"""Settings of an identification (a frozen dataclass, checked on construction)."""

from __future__ import annotations

import math
from dataclasses import dataclass

HESSIANS = ("exact", "gauss-newton")


@dataclass(frozen=True)
class IdentificationOptions:
    """How the output-error least-squares problem is transcribed and solved.

    Attributes
    ----------
    samples_per_interval
        Samples per collocation interval: the mesh is every ``q``-th sample; the
        states between mesh points follow the collocation polynomial. 1 collocates
        every sample interval; larger values make the problem smaller (the model's
        motion must still be resolved: the re-integration check reports it).
    degree
        Radau collocation degree (order ``2 degree - 1`` at the mesh points).
    hessian
        ``"exact"`` (default): IPOPT with the exact Hessian of the Lagrangian.
        ``"gauss-newton"``: its Gauss-Newton part ``J_r' J_r`` only (cheaper per
        iteration; reliable only from a start close to the solution, see the module
        notes of :mod:`laksa_ocp.identification`).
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
        CVODES tolerances of the replays (initial guesses, final re-integration check).
    print_level
        IPOPT print level (0: silent).
    """

    samples_per_interval: int = 1
    degree: int = 3
    hessian: str = "exact"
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
    rtol: float = 1e-8
    atol: float = 1e-10
    print_level: int = 0

    def __post_init__(self) -> None:
        def bad(name: str, allowed: str) -> None:
            raise ValueError(f"IdentificationOptions.{name} = {getattr(self, name)!r}; allowed: {allowed}")

        if not (isinstance(self.samples_per_interval, int) and self.samples_per_interval >= 1):
            bad("samples_per_interval", "an integer >= 1")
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
        for name in ("tol", "window_tol", "rtol", "atol"):
            if not (0 < getattr(self, name) < 1):
                bad(name, "a number in (0, 1)")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            bad("max_iter", "an integer >= 1")
        if not (math.isfinite(self.threshold) and self.threshold > 0):
            bad("threshold", "a number > 0")
        if not (0 < self.rank_tolerance < 1):
            bad("rank_tolerance", "a number in (0, 1)")
