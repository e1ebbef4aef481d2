"""Ctrl-C inside CasADi's C code.

When SIGINT lands while CVODES (or another CasADi plugin) runs, CasADi calls Python's signal
handler from its own interrupt check; the ``KeyboardInterrupt`` that the handler raises is
turned into a plain ``RuntimeError`` ("CV_RHSFUNC_FAIL") whose text does not say that it was
an interrupt. Code that catches integrator failures would then treat Ctrl-C as a failed
integration and go on. :func:`recorded` (the command line runs inside it) records every
SIGINT before raising, and :func:`failure_text`, called wherever an integrator's
``RuntimeError`` is caught, re-raises ``KeyboardInterrupt`` when one was recorded.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

_pending = False


def _record_and_raise(signum: int, frame: FrameType | None) -> None:
    global _pending
    _pending = True
    raise KeyboardInterrupt


@contextlib.contextmanager
def recorded() -> Iterator[None]:
    """While inside, SIGINT records itself before raising ``KeyboardInterrupt`` (main thread
    only); the previous handler is restored on the way out and the record cleared."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _record_and_raise)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        clear()


def clear() -> None:
    """Forget a recorded SIGINT (once its ``KeyboardInterrupt`` has been handled)."""
    global _pending
    _pending = False


def raise_if_interrupted(exc: BaseException) -> None:
    """Raise ``KeyboardInterrupt`` if ``exc`` comes from a Ctrl-C rather than a failure."""
    if _pending or "KeyboardInterrupt" in str(exc):
        clear()
        raise KeyboardInterrupt from None


def failure_text(exc: BaseException) -> str:
    """The last line of a caught CasADi error, after :func:`raise_if_interrupted`."""
    raise_if_interrupted(exc)
    text = str(exc).strip().splitlines()
    return text[-1] if text else "unknown error"
