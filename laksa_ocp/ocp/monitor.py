"""Watching IPOPT while it runs: Ctrl-C and progress lines.

IPOPT (through CasADi) turns a Ctrl-C into an exception inside the solve and then ends
it as ``NonIpopt_Exception_Thrown``, which looks like a failed solve. While a solve runs,
:func:`watched` installs its own SIGINT handler, which only raises a flag; an IPOPT
``iteration_callback`` (:class:`IterationMonitor`) reads it at the next iteration and
stops the solve (``User_Requested_Stop``), and the caller raises ``KeyboardInterrupt``
once IPOPT has returned, so an interrupted solve is never taken for a result.

The same callback prints one progress line every few seconds (iteration, objective,
largest constraint violation) inside :func:`progress_lines`, which the CLI uses when
IPOPT's own output is off.
"""

from __future__ import annotations

import contextlib
import contextvars
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

import casadi as ca
import numpy as np

_PROGRESS: contextvars.ContextVar[float | None] = contextvars.ContextVar("ipopt_progress", default=None)
_PREFIX: contextvars.ContextVar[str] = contextvars.ContextVar("ipopt_progress_prefix", default="")


@contextlib.contextmanager
def progress_lines(every: float = 5.0, prefix: str = "") -> Iterator[None]:
    """Inside this block, every IPOPT solve prints a progress line every ``every`` s
    (``prefix`` before its label: which of several parallel solves it is)."""
    token, named = _PROGRESS.set(every), _PREFIX.set(prefix)
    try:
        yield
    finally:
        _PREFIX.reset(named)
        _PROGRESS.reset(token)


def progress_interval() -> float | None:
    """The interval of the enclosing :func:`progress_lines` (``None`` outside one)."""
    return _PROGRESS.get()


class IterationMonitor(ca.Callback):
    """IPOPT ``iteration_callback``: stops the solve when :attr:`interrupted` is set and
    prints progress lines when asked (see the module docstring).

    Parameters
    ----------
    nx, ng, np_
        Sizes of the NLP's variables, constraints and parameters.
    lbg, ubg
        Constraint bounds (for the violation in the progress line).
    """

    def __init__(self, nx: int, ng: int, np_: int, lbg: np.ndarray, ubg: np.ndarray):
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_, "f": 1}
        self.lbg, self.ubg = np.asarray(lbg, float), np.asarray(ubg, float)
        self.interrupted = False
        self.iteration = 0
        self.every: float | None = None
        self.label = ""
        self._last = 0.0
        self.construct("iteration_monitor", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = self.sizes[ca.nlpsol_out(i)]
        return ca.Sparsity.scalar() if ca.nlpsol_out(i) == "f" else ca.Sparsity.dense(n, 1)

    def start(self, label: str = "") -> None:
        """Reset for a new solve."""
        self.iteration, self.label, self._last = 0, _PREFIX.get() + label, time.monotonic()
        self.every = _PROGRESS.get()

    def eval(self, arg: list[Any]) -> list[int]:
        self.iteration += 1
        if self.every is not None and time.monotonic() - self._last >= self.every:
            self._last = time.monotonic()
            names = [ca.nlpsol_out(i) for i in range(ca.nlpsol_n_out())]
            f = float(arg[names.index("f")])
            g = np.asarray(arg[names.index("g")]).ravel()
            viol = float(np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0))
            print(
                f"    {self.label}IPOPT iteration {self.iteration}: NLP objective {f:.6g}, "
                f"max constraint violation {viol:.2e}",
                flush=True,
            )
        return [1 if self.interrupted else 0]


@contextlib.contextmanager
def watched(monitor: IterationMonitor | None, label: str = "") -> Iterator[None]:
    """Run one solve with ``monitor`` watching: SIGINT sets its flag (main thread only),
    and ``KeyboardInterrupt`` is raised after the solve if it was set."""
    if monitor is None:
        yield
        return
    monitor.interrupted = False
    monitor.start(label)
    previous = None
    if threading.current_thread() is threading.main_thread():

        def _flag(signum, frame):
            monitor.interrupted = True

        previous = signal.signal(signal.SIGINT, _flag)
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if monitor.interrupted:
        raise KeyboardInterrupt
