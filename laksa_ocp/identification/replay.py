"""The model flown with the recorded controls (CVODES), sample interval by sample interval.

Used for the initial guess of the collocation states and to check an estimate by
re-integration: the controls are interpolated linearly between samples as in the
collocation problem.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model import Model
from ..quantities import quantity


@dataclass
class Replay:
    """Integrator of ``model`` over one sample interval with linear controls.

    Parameters
    ----------
    model
        The model.
    rtol, atol
        CVODES tolerances.
    """

    model: Model
    rtol: float = 1e-8
    atol: float = 1e-10
    _integrator: ca.Function | None = field(default=None, repr=False)

    @property
    def integrator(self) -> ca.Function:
        if self._integrator is None:
            m = self.model
            nu, n_p = m.n_controls, m.n_parameters
            y = ca.SX.sym("y", m.n_states)
            s = ca.SX.sym("s")  # fraction of the interval
            par = ca.SX.sym("par", 2 * nu + 2 + n_p)
            ua, ub = par[:nu], par[nu : 2 * nu]
            ta, h, p = par[2 * nu], par[2 * nu + 1], par[2 * nu + 2 :]
            L, T, F = m.scales(p)
            u_si = ua + s * (ub - ua)
            u = ca.vertcat(*[u_si[i] / quantity(c.quantity).scale(L, T, F) for i, c in enumerate(m.controls)])
            ode = h / T * m.ode((ta + s * h) / T, y, u, p)
            opts = {
                "abstol": self.atol,
                "reltol": self.rtol,
                "max_num_steps": 100_000,
                "linear_solver": "csparse",
            }
            dae = {"x": y, "t": s, "p": par, "ode": ode}
            self._integrator = ca.integrator("replay", "cvodes", dae, 0.0, 1.0, opts)
        return self._integrator

    def run(
        self, p: np.ndarray, y0: np.ndarray, time: np.ndarray, controls: np.ndarray, *, limit: float = 1e3
    ) -> tuple[np.ndarray, int]:
        """States at the sample times from ``y0`` at ``time[0]``.

        Returns
        -------
        Y, n_done
            ``(1 + n_done, nx)`` states (``y0`` first) and the number of sample
            intervals integrated: fewer than ``len(time) - 1`` when the integrator
            failed or a state left ``[-limit, limit]``.
        """
        F = self.integrator
        cols = [np.asarray(y0, float)]
        y = cols[0]
        n_done = 0
        for k in range(time.size - 1):
            par = np.concatenate([controls[k], controls[k + 1], [time[k], time[k + 1] - time[k]], p])
            try:
                xf = np.asarray(F(x0=y, p=par)["xf"])
            except RuntimeError:
                break
            if not np.all(np.isfinite(xf)) or np.abs(xf).max() > limit:
                break
            y = xf[:, -1]
            cols.append(y)
            n_done += 1
        return np.stack(cols), n_done
