"""Execute every tutorial notebook (committed without outputs) top to bottom.

A notebook whose metadata holds ``"laksa_ocp": {"slow": true}`` (the AP2 benchmark, about
three minutes) runs under ``pytest -m slow``. A cell may take up to ten minutes of wall time,
an hour in a slow notebook (a crosswind solve with its mesh refinement is about four
minutes of CPU, many times that in wall time on a shared machine): the timeout catches a
hung kernel, not a slow one."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).parents[2] / "notebooks").glob("*.ipynb"))


def _slow(path: Path) -> bool:
    return json.loads(path.read_text()).get("metadata", {}).get("laksa_ocp", {}).get("slow", False)


def _param(path: Path):
    return pytest.param(path, id=path.name, marks=[pytest.mark.slow] if _slow(path) else [])


@pytest.mark.parametrize("path", [_param(p) for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("JUPYTER_PLATFORM_DIRS", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    assert all(c.get("outputs", []) == [] for c in nb.cells if c.cell_type == "code"), (
        "commit without outputs"
    )
    client = nbclient.NotebookClient(
        nb,
        timeout=3600 if _slow(path) else 600,
        kernel_name="python3",
        resources={"metadata": {"path": str(tmp_path)}},
    )
    client.execute()
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
