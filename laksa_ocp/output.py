"""Safe writing of results: checked targets, staged folders renamed into place, valid JSON.

A result folder is written in three steps:

1. :func:`check_output_folder` before the expensive work: the target is not an existing
   file, not under a system folder, and its nearest existing parent is a writable folder.
2. :class:`StagedFolder` collects the files in a hidden temporary folder beside the target
   (same file system, so the final rename is atomic).
3. :meth:`StagedFolder.commit` renames it into place:

   - a **good** result replaces the target (a previous result there is removed only
     after the new one is in place);
   - a **failed** result (the computation did not succeed, or ended in a physically
     impossible state) never replaces anything: it goes to ``<target>.failed/`` beside
     the target, which keeps its previous contents, and the CLI exits with code 3;
   - an **interrupted** or crashed run (:meth:`StagedFolder.discard`, also on leaving
     the ``with`` block by an exception) leaves nothing but what was there before.

JSON files are written by :func:`write_json`: strictly valid JSON (no ``NaN``/``Infinity``
tokens); a non-finite number becomes ``null`` and its dotted path and value are listed
under the top-level key ``"non_finite"``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from .exceptions import LaksaError

#: folders no result may be written under
SYSTEM_FOLDERS = ("/proc", "/sys", "/dev")


class OutputError(LaksaError):
    """An output path that cannot take a result (checked before any work)."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def _check_location(path: Path, what: str) -> Path:
    path = Path(os.path.abspath(path))
    for sysdir in SYSTEM_FOLDERS:
        if path == Path(sysdir) or Path(sysdir) in path.parents:
            raise OutputError(f"{what} '{path}': no results under the system folder {sysdir}")
    base = _nearest_existing(path.parent)
    if not base.is_dir():
        raise OutputError(f"{what} '{path}': '{base}' is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(f"{what} '{path}': the folder '{base}' is not writable")
    return path


def check_output_folder(path: str | Path) -> Path:
    """Check that ``path`` can take a result folder; returns it absolute.

    Raises
    ------
    OutputError
        If ``path`` is an existing file, lies under a system folder, or its nearest
        existing parent is not a writable folder.
    """
    path = _check_location(Path(path), "output folder")
    if path.exists() and not path.is_dir():
        raise OutputError(f"output folder '{path}' is an existing file; give a folder")
    if path.is_dir() and not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"output folder '{path}' is not writable")
    return path


def check_output_file(path: str | Path) -> Path:
    """Check that ``path`` can take a file (e.g. ``--json``); returns it absolute.

    Missing parent folders are created when the file is written.

    Raises
    ------
    OutputError
        If ``path`` is a folder, lies under a system folder, or its nearest existing
        parent is not a writable folder.
    """
    path = _check_location(Path(path), "output file")
    if path.is_dir():
        raise OutputError(f"output file '{path}' is a folder; give a file name")
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputError(f"output file '{path}' is not writable")
    return path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def usual_permissions(path: str | Path) -> None:
    """Give a file or folder made by :mod:`tempfile` (private: 0600/0700) the
    permissions an ordinary ``open``/``mkdir`` would have given it (the umask's)."""
    path = Path(path)
    os.chmod(path, (0o777 if path.is_dir() else 0o666) & ~_umask())


def failed_folder(target: str | Path) -> Path:
    """Where a failed run's result goes: ``<target>.failed`` beside ``target``."""
    target = Path(target)
    return target.with_name(target.name + ".failed")


class StagedFolder:
    """A temporary folder beside ``target`` that becomes ``target`` (or
    ``<target>.failed``) when committed; see the module docstring.

    Use as a context manager: leaving the block by an exception (including
    ``KeyboardInterrupt``) discards the staged files.
    """

    def __init__(self, target: str | Path):
        self.target = check_output_folder(target)
        self.target.parent.mkdir(parents=True, exist_ok=True)
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.partial-", dir=self.target.parent))
        usual_permissions(self.path)
        self.final: Path | None = None

    def __enter__(self) -> StagedFolder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.final is None:
            self.discard()

    def commit(self, good: bool) -> Path:
        """Move the staged files into place; returns where they went.

        ``good``: replace ``target``; otherwise the files go to ``<target>.failed`` (any
        older failed result there is replaced) and ``target`` is left as it was.
        """
        dest = self.target if good else failed_folder(self.target)
        old = None
        if dest.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
            os.rename(dest, old / dest.name)
        os.rename(self.path, dest)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        if good:
            stale = failed_folder(self.target)
            if stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
        self.final = dest
        return dest

    def discard(self) -> None:
        """Remove the staged files (nothing is written)."""
        shutil.rmtree(self.path, ignore_errors=True)
        self.final = self.final or self.path


def json_ready(obj: Any, path: str = "", found: dict[str, str] | None = None) -> Any:
    """A copy of ``obj`` that :func:`json.dumps` accepts with ``allow_nan=False``: NumPy
    values become Python ones, non-finite floats ``None`` (their dotted paths and values
    are recorded in ``found``), unknown objects their ``str``."""
    found = {} if found is None else found
    if isinstance(obj, dict):
        return {str(k): json_ready(v, f"{path}.{k}" if path else str(k), found) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v, f"{path}[{i}]", found) for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist(), path, found)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if math.isfinite(v):
            return v
        found[path or "."] = str(v)
        return None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def json_text(data: dict[str, Any]) -> str:
    """Strict JSON text of ``data`` (see :func:`json_ready`); non-finite values are
    listed under ``"non_finite"`` with the reason ``"nan"``, ``"inf"`` or ``"-inf"``."""
    found: dict[str, str] = {}
    clean = json_ready(data, "", found)
    if found:
        clean["non_finite"] = {
            "note": "these values were not finite numbers and are written as null",
            **found,
        }
    return json.dumps(clean, indent=1, allow_nan=False)


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` as strict JSON to ``path`` atomically (a temporary file beside it,
    renamed); missing parent folders are created."""
    path = check_output_file(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json_text(data)
    with replacing(path, "w") as f:
        f.write(text)
    return path


@contextlib.contextmanager
def replacing(path: str | Path, mode: str = "wb") -> Iterator[IO]:
    """A file open for writing that takes the place of ``path`` only when the block ends
    normally (a temporary file beside it, renamed); on any exception, including
    ``KeyboardInterrupt``, ``path`` keeps its previous contents."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
        usual_permissions(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
