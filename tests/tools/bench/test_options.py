"""The bench's option checks (tools/bench/options.py): one BenchError line naming the option."""

from __future__ import annotations

import argparse
import sys

import pytest

from swarm.planners import ALGORITHMS
from swarm.planners.config import OptionError, add_algorithm_arguments
from tools.bench.options import (BenchError, grid_list, int_list, require_distributed, resolve_algorithms, resolve_jobs,
                                 typed_command)
from tools.commands import planner_config


def test_resolve_algorithms():
    assert resolve_algorithms(None, ALGORITHMS) == list(ALGORITHMS) and len(ALGORITHMS) == 8
    assert {"binswarm", "frontier", "proposed", "oracle"} <= set(ALGORITHMS)
    assert resolve_algorithms("bin, proposed,bin", ALGORITHMS) == ["bin", "proposed"]
    for bad in ("", "proposed,nonesuch"):
        with pytest.raises(BenchError, match="--algorithms"):
            resolve_algorithms(bad, ALGORITHMS)


def test_lists():
    assert int_list("2, 4,8", "--x") == [2, 4, 8]
    assert grid_list("20x20,40X30", "--g") == [(20, 20), (40, 30)]
    for bad in ("", "2,four"):
        with pytest.raises(BenchError, match="--x"):
            int_list(bad, "--x")
    for bad in ("", "20by20", "0x5", "2x3x4"):
        with pytest.raises(BenchError, match="--g"):
            grid_list(bad, "--g")


def test_usage_errors_are_option_errors():
    """swarm/cli.py's main turns every OptionError into one line and exit code 2."""
    assert issubclass(BenchError, OptionError)
    with pytest.raises(BenchError, match="ground truth"):
        require_distributed(["proposed", "oracle"], "--swarm")
    with pytest.raises(BenchError, match="--jobs"):
        resolve_jobs(argparse.Namespace(jobs=0))


def test_planner_config_checks_every_knob():
    p = argparse.ArgumentParser()
    add_algorithm_arguments(p)
    assert planner_config(p.parse_args(["--set", "binswarm.replan_every=2"])).options == {
        "binswarm": {"replan_every": 2}}
    for argv in (["--set", "binswarm.nope=1"], ["--set", "magic.x=1"], ["--horizon", "0"]):
        with pytest.raises(OptionError):
            planner_config(p.parse_args(argv))


def test_the_report_names_the_command_as_typed(monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/usr/bin/swarm", "bench", "--out", "a b"])
    assert typed_command() == "swarm bench --out 'a b'"
