"""The model flown with the recorded controls (CVODES), one collocation interval per call.

Used for the initial guess of the collocation states and to check an estimate by
re-integration. Within an interval the controls are the recorded samples joined
linearly, as in the collocation problem; the integrator reports the state at the
collocation points of the interval.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..interrupts import raise_if_interrupted
from ..model import Model
from ..quantities import quantity


@dataclass
class Replay:
    """CVODES over one mesh interval of up to ``segments`` sample intervals.

    Parameters
    ----------
    model
        The model.
    points
        Output points: fractions in ``(0, 1]`` of the interval (the Radau points).
    segments
        Maximum number of sample intervals in a mesh interval.
    rtol, atol
        CVODES tolerances.
    """

    model: Model
    points: np.ndarray
    segments: int = 1
    rtol: float = 1e-8
    atol: float = 1e-10
    _integrator: ca.Function | None = field(default=None, repr=False)

    @property
    def integrator(self) -> ca.Function:
        if self._integrator is None:
            m = self.model
            nu, n_p, q = m.n_controls, m.n_parameters, self.segments
            y = ca.SX.sym("y", m.n_states)
            s = ca.SX.sym("s")  # fraction of the interval
            Uk = ca.SX.sym("U", nu, q + 1)  # recorded controls at the breakpoints
            sk = ca.SX.sym("sk", q + 1)  # breakpoints, 0 = sk[0] <= ... <= sk[q] = 1
            ta, h, p = ca.SX.sym("ta"), ca.SX.sym("h"), ca.SX.sym("p", n_p)
            u_si = Uk[:, 0]
            for j in range(q):
                frac = (s - sk[j]) / ca.fmax(sk[j + 1] - sk[j], 1e-12)
                piece = Uk[:, j] + ca.fmin(ca.fmax(frac, 0), 1) * (Uk[:, j + 1] - Uk[:, j])
                u_si = ca.if_else(s >= sk[j], piece, u_si)
            L, T, F = m.scales(p)
            u = ca.vertcat(*[u_si[i] / quantity(c.quantity).scale(L, T, F) for i, c in enumerate(m.controls)])
            ode = h / T * m.ode((ta + s * h) / T, y, u, p)
            par = ca.vertcat(ca.vec(Uk), sk, ta, h, p)
            opts = {
                "abstol": self.atol,
                "reltol": self.rtol,
                "max_num_steps": 100_000,
                "linear_solver": "csparse",
            }
            dae = {"x": y, "t": s, "p": par, "ode": ode}
            grid = [float(c) for c in self.points]
            self._integrator = ca.integrator("replay", "cvodes", dae, 0.0, grid, opts)
        return self._integrator

    def interval(
        self, p: np.ndarray, y0: np.ndarray, time: np.ndarray, controls: np.ndarray
    ) -> np.ndarray | None:
        """States ``(nx, len(points))`` at the output points of the interval spanned by
        the samples ``time`` (with their ``controls``), from ``y0`` at ``time[0]``;
        ``None`` when the integrator fails."""
        q = self.segments
        n = time.size - 1
        if not 1 <= n <= q:
            raise ValueError(f"an interval of {n} sample intervals; this replay takes 1 to {q}")
        sk = np.concatenate([(time - time[0]) / (time[-1] - time[0]), np.ones(q - n)])
        Uk = np.vstack([controls, np.repeat(controls[-1:], q - n, axis=0)]).T
        par = np.concatenate([Uk.T.ravel(), sk, [time[0], time[-1] - time[0]], p])
        try:
            out = np.asarray(self.integrator(x0=y0, p=par)["xf"])
        except RuntimeError as exc:
            raise_if_interrupted(exc)
            return None
        return out if np.all(np.isfinite(out)) else None

    def run(
        self,
        p: np.ndarray,
        y0: np.ndarray,
        mesh: np.ndarray,
        time: np.ndarray,
        controls: np.ndarray,
        *,
        limit: float = 1e3,
    ) -> tuple[np.ndarray, int]:
        """Fly the intervals between consecutive ``mesh`` sample indices from ``y0``.

        Returns
        -------
        Z, n_done
            State columns (``y0``, then the output points of each interval flown) and
            the number of intervals flown: fewer than ``len(mesh) - 1`` when the
            integrator failed or a state left ``[-limit, limit]``.
        """
        cols = [np.asarray(y0, float)[:, None]]
        y = cols[0][:, 0]
        n_done = 0
        for a, b in zip(mesh[:-1], mesh[1:], strict=True):
            out = self.interval(p, y, time[a : b + 1], controls[a : b + 1])
            if out is None or np.abs(out).max() > limit:
                break
            cols.append(out)
            y = out[:, -1]
            n_done += 1
        return np.hstack(cols), n_done
