"""Monte-Carlo summary files: written whole or not at all (a failure or an interrupt
while writing leaves the previous CSV and JSON, and no temporary file)."""

from __future__ import annotations

import contextlib
import csv
import json

import pytest

from laksa_ocp.ocp import montecarlo
from laksa_ocp.ocp.montecarlo import Distribution, MonteCarloResult, MonteCarloSpec, RunResult

WIND = "environment.wind_speed"


def _result(runs: int) -> MonteCarloResult:
    spec = MonteCarloSpec((Distribution(WIND, "uniform", 8.0, 12.0, "m/s"),), runs=runs, seed=1)
    rows = [
        RunResult(i, {WIND: 8.0 + i}, 1000.0 + i, 3e4 + i, i == 1, "ground" if i == 1 else "", 12.0, 0.0)
        for i in range(runs)
    ]
    return MonteCarloResult(rows, "power", "W", spec, wall_s=1.0)


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_summary_files_are_written_whole(tmp_path):
    written = _result(2).write(tmp_path / "study" / "mc.csv")
    assert [p.name for p in written] == ["mc.csv", "mc.json"]
    with written[0].open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["run"]) for r in rows] == [0, 1] and rows[1]["crashed"] == "1"
    info = json.loads(written[1].read_text())
    assert len(info["runs"]) == 2 and info["summary"]["runs"] == 2


def test_a_failed_or_interrupted_write_leaves_the_previous_files(tmp_path, monkeypatch):
    _result(2).write(tmp_path / "mc")
    before = _files(tmp_path)
    more = _result(3)

    def broken(data):
        raise TypeError("not serialisable")

    # the summary cannot be made: nothing is touched
    monkeypatch.setattr(montecarlo, "json_text", broken)
    with pytest.raises(TypeError):
        more.write(tmp_path / "mc")
    assert _files(tmp_path) == before
    monkeypatch.undo()

    # interrupted halfway through the JSON file, the CSV already written: neither moves
    real = montecarlo.replacing

    class Half:
        def __init__(self, fh):
            self.fh = fh

        def write(self, data: bytes) -> None:
            self.fh.write(data[: len(data) // 2])
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def halfway(path, mode):
        with real(path, mode) as fh:
            yield Half(fh) if path.suffix == ".json" else fh

    monkeypatch.setattr(montecarlo, "replacing", halfway)
    with pytest.raises(KeyboardInterrupt):
        more.write(tmp_path / "mc")
    assert _files(tmp_path) == before  # no partial file, no temporary file left
    monkeypatch.undo()

    more.write(tmp_path / "mc")
    assert len(json.loads((tmp_path / "mc.json").read_text())["runs"]) == 3
