"""Command-line options declared once (cli_common.SHARED_OPTIONS) for several subcommands."""

import argparse

import pytest

from laksa_ocp import checks
from laksa_ocp.cli_common import add_shared_options


def _parser(**helps):
    p = argparse.ArgumentParser(prog="x", exit_on_error=False)
    add_shared_options(p, "--set", "--intervals", "--refine", **helps)
    return p


def test_each_parse_gets_its_own_list_of_sets():
    p = _parser()
    first = p.parse_args(["--set", "kite.mass=1"])
    second = p.parse_args([])
    assert first.set == ["kite.mass=1"] and second.set == []
    assert _parser().parse_args([]).set == []


def test_grid_options_are_range_checked_while_parsing():
    p = _parser()
    assert p.parse_args(["--intervals", "12", "--refine", "0"]).intervals == 12
    for argv in (["--intervals", "0"], [f"--intervals={checks.MAX_INTERVALS + 1}"], ["--refine", "-1"]):
        with pytest.raises(argparse.ArgumentError, match="outside"):
            p.parse_args(argv)


def test_a_help_override_must_name_an_option_added():
    assert "first solve" in _parser(refine="passes of the first solve").format_help()
    with pytest.raises(ValueError, match="degree"):
        _parser(degree="not added here")


def test_the_multistart_line_names_every_start_and_the_one_kept():
    from laksa_ocp.cli import multistart_line

    record = {
        "starts": [
            {"success": True, "objective": 4947.969641, "status": "Solve_Succeeded"},
            {"success": False, "objective": 12.0, "status": "Infeasible_Problem_Detected"},
        ],
        "compared_on_intervals": 15,
        "kept": 0,
    }
    line = multistart_line(record)
    assert "2 starts on 15 intervals" in line
    assert "4947.97" in line and "failed (Infeasible_Problem_Detected)" in line
    assert line.endswith("start 0 kept")
