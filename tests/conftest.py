"""Shared test helpers: reference data access."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


def load_reference(model: str, case: str, name: str) -> dict:
    """Read ``tests/data/<model>/<case>/<name>.json``."""
    with open(DATA / model / case / f"{name}.json") as fh:
        return json.load(fh)


def complex_array(d: dict) -> np.ndarray:
    """``{"re": [...], "im": [...]}`` -> complex array."""
    return np.asarray(d["re"]) + 1j * np.asarray(d["im"])


def sort_eigenvalues(lam: np.ndarray) -> np.ndarray:
    """Sort by real part then imaginary part, descending."""
    lam = np.asarray(lam)
    return lam[np.lexsort((-lam.imag, -lam.real))]


@pytest.fixture
def reference():
    return load_reference
