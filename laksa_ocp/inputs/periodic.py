"""The ``[periodic_orbit]`` section of a problem file."""

from __future__ import annotations

from ..periodic import PeriodicOptions, PeriodicSettings
from .schema import read_block
from .toml import Reader, time_value


def read_periodic_settings(r: Reader, time_scale: float) -> PeriodicSettings:
    """Read ``[periodic_orbit]``::

        [periodic_orbit]
        period = "law"                          # or { value = 5.4, unit = "tau" } (or "s")
        free_period = false                     # true: autonomous system, period is a guess
        start = { value = 0.0, unit = "tau" }   # tau0
        step = { value = 0.005, unit = "tau" }  # output step of the trajectory
        tol = 1e-9                              # on max|x(T) - x(0)| (dimensionless)
        max_iter = 10                           # and every other key of PeriodicOptions
        rtol = 1e-10
        atol = 1e-10

    Parameters
    ----------
    r
        A :class:`~laksa_ocp.inputs.toml.Reader` on the section.
    time_scale
        Seconds per tau (for values given in seconds).
    """
    period: float | None = None
    if isinstance(r.data.get("period", "law"), str):
        r.get("period", str, "law", choices=("law",))
    else:
        period = time_value(r, "period", time_scale, None, positive=True)
    options = read_block(PeriodicOptions, r, finish=False)
    return read_block(PeriodicSettings, r, time_scale=time_scale, period=period, options=options)
