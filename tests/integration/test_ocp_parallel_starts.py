"""The README's main problem with its two coarse starts in two worker processes: the
same numbers as one after the other in this process (each start's arithmetic is the
serial path's), to the last bit. Slow: two solves of kite_flex/crosswind_pumping on its
declared grid (about 150 s of CPU each)."""

from __future__ import annotations

import pytest

import laksa_ocp as lk

pytestmark = pytest.mark.slow


def test_crosswind_starts_in_processes_give_the_serial_optimum_bit_for_bit():
    prob = lk.load_problem("kite_flex/crosswind_pumping")
    serial = prob.solve(refine=0, jobs=1)
    parallel = prob.solve(refine=0, jobs=2)
    ms_s, ms_p = serial.stats["multistart"], parallel.stats["multistart"]
    assert (ms_s["processes"], ms_p["processes"]) == (1, 2)
    for a, b in zip(ms_s["starts"], ms_p["starts"], strict=True):
        assert (a["status"], a["objective"], a["period_s"], a["iterations"]) == (
            b["status"],
            b["objective"],
            b["period_s"],
            b["iterations"],
        )
    assert ms_p["kept"] == ms_s["kept"]
    assert parallel.success and serial.success
    assert parallel.objective == serial.objective and parallel.period == serial.period
    assert parallel.stats["iterations"] == serial.stats["iterations"]
