"""Timing helper shared by the bench scripts (they run as ``python bench/<script>.py``,
so this folder is on the import path)."""

from __future__ import annotations

import time
from collections.abc import Callable


def per_call(
    f: Callable[[], object], seconds: float = 0.5, clock: Callable[[], float] = time.perf_counter
) -> float:
    """Mean ``clock`` time of ``f()`` (after one warm-up call) over at least ``seconds``
    of that clock: wall time by default, CPU time with ``clock=time.process_time``."""
    f()
    n, t0 = 0, clock()
    while clock() - t0 < seconds:
        f()
        n += 1
    return (clock() - t0) / n
