"""Exception hierarchy of laksa-ocp.

Every error raised on purpose by the package derives from :class:`LaksaError`, so a
caller can catch all of them at once while still telling bad input
(:class:`ParameterError`, :class:`ProblemError`) from a failed computation
(:class:`ConvergenceError`, :class:`SimulationError`).
"""

from __future__ import annotations

from typing import Any


class LaksaError(Exception):
    """Base class of every error raised by laksa-ocp."""


class ModelError(LaksaError):
    """A model is malformed (duplicate names, missing units, free symbols...)."""


class ParameterError(LaksaError, ValueError):
    """A parameter file or value is invalid.

    Parameters
    ----------
    message
        What is wrong and what is allowed.
    file
        The file the value came from, if any.
    key
        The dotted key of the offending entry, if any.
    """

    def __init__(self, message: str, *, file: str | None = None, key: str | None = None):
        self.file = file
        self.key = key
        where = []
        if file is not None:
            where.append(f"file '{file}'")
        if key is not None:
            where.append(f"key '{key}'")
        prefix = (", ".join(where) + ": ") if where else ""
        super().__init__(prefix + message)


class ProblemError(ParameterError):
    """A problem description (``problems/*.toml``) is invalid."""


class ResultFileError(LaksaError):
    """A saved result (trajectory, solution folder, summary) that cannot be read: missing,
    truncated, corrupt or written by something else. The message names the file and what
    is missing."""


class ConvergenceError(LaksaError):
    """A nonlinear solve (trim, optimisation) did not converge.

    The last iterate and solver statistics are kept so nothing computed is lost.
    """

    def __init__(self, message: str, *, last_iterate: Any = None, stats: dict | None = None):
        super().__init__(message)
        self.last_iterate = last_iterate
        self.stats = stats or {}


class SimulationError(LaksaError):
    """An integration failed before reaching its end time.

    ``partial`` holds the trajectory computed up to the failure.
    """

    def __init__(self, message: str, *, partial: Any = None):
        super().__init__(message)
        self.partial = partial
