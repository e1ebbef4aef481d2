"""Ctrl-C inside CasADi's C code.

When SIGINT lands while CVODES (or another CasADi plugin) runs, CasADi calls Python's signal
handler from its own interrupt check; the ``KeyboardInterrupt`` that the handler raises is
turned into a plain ``RuntimeError`` ("CV_RHSFUNC_FAIL") whose text does not say that it was
an interrupt. Code that catches integrator failures would then treat Ctrl-C as a failed
integration and go on. :func:`recorded` (the command line runs inside it) records every
SIGINT before raising, and :func:`failure_text`, called wherever an integrator's
``RuntimeError`` is caught, re-raises ``KeyboardInterrupt`` when one was recorded. CasADi
also writes its own echo of the interrupt to ``sys.stderr`` ("rhs failed:
KeyboardInterrupt", "the right-hand side routine failed ..."); inside :func:`recorded` what
is written to ``sys.stderr`` after a SIGINT is held back, so that the interrupted command
ends with its own single line.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType
from typing import TextIO

_pending = False
_seen = False  # a SIGINT arrived inside the current `recorded` block (not cleared by handling)


def _record_and_raise(signum: int, frame: FrameType | None) -> None:
    global _pending, _seen
    _pending = _seen = True
    raise KeyboardInterrupt


class _QuietAfterInterrupt:
    """``sys.stderr`` as seen inside :func:`recorded`: written through until a SIGINT
    arrives, held back after it (CasADi's echo of the interrupt and what follows)."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        return len(text) if _seen else self._stream.write(text)

    def flush(self) -> None:
        self._stream.flush()

    def __getattr__(self, name: str):
        return getattr(self._stream, name)


@contextlib.contextmanager
def recorded() -> Iterator[None]:
    """While inside, SIGINT records itself before raising ``KeyboardInterrupt`` (main thread
    only) and what is written to ``sys.stderr`` after it is held back; the previous handler
    and stream are restored on the way out and the record cleared."""
    global _seen
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, _record_and_raise)
    stream = sys.stderr
    sys.stderr = _QuietAfterInterrupt(stream)
    try:
        yield
    finally:
        sys.stderr = stream
        signal.signal(signal.SIGINT, previous)
        clear()
        _seen = False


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
