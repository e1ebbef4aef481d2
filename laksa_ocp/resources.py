"""Locate the bundled ``models/`` and ``problems/`` folders.

In a source checkout (or an editable install) they are the repository's top-level
folders; in a wheel they are installed as ``laksa_ocp/_data/{models,problems}``.
"""

from __future__ import annotations

from pathlib import Path

_PKG = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """The folder of bundled ``"models"`` or ``"problems"``."""
    if kind not in ("models", "problems"):
        raise ValueError("kind must be 'models' or 'problems'")
    for candidate in (_PKG.parent / kind, _PKG / "_data" / kind):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"bundled folder '{kind}' not found next to {_PKG}")


def bundled_problems() -> list[str]:
    """Names (``model/problem``) of every bundled problem."""
    root = data_dir("problems")
    return sorted(str(p.relative_to(root).with_suffix("")) for p in root.rglob("*.toml"))


def model_file(model: str, name: str = "default") -> Path:
    """Path of ``models/<model>/<name>.toml``."""
    return data_dir("models") / model / f"{name}.toml"
