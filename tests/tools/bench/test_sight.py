"""`swarm bench --sight`: binswarm knowing the true obstacles further than its robots sensed."""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.belief import Belief
from swarm.cli import main
from tools.bench.rows import select_rows
from tools.bench.sight import ALL, parse_sight, run_sight_batch, sight_label, sighted
from tools.bench.trials import run_trial

ROW = select_rows([4], ["4:20x20"])[0]


def _belief(searched: np.ndarray, truth: np.ndarray) -> Belief:
    b = Belief.empty(searched.shape)
    b.searched[:] = searched
    b.obstacle[:] = truth & searched  # what sensing the searched cells told
    return b


grids = st.integers(3, 9).flatmap(lambda n: st.tuples(
    st.lists(st.booleans(), min_size=n * n, max_size=n * n).map(lambda v: np.array(v).reshape(n, n)),
    st.lists(st.booleans(), min_size=n * n, max_size=n * n).map(lambda v: np.array(v).reshape(n, n))))


@settings(max_examples=60, deadline=None)
@given(grids, st.integers(0, 4))
def test_sight_adds_only_true_obstacles_within_reach_and_grows_with_it(pair, r):
    searched, truth = pair
    b = _belief(searched, truth)
    seen = sighted(b, truth, r).obstacle
    assert not (seen & ~truth).any()  # nothing made up
    assert (seen >= b.obstacle).all()  # nothing forgotten
    rows, cols = np.nonzero(searched)
    for i, j in zip(*np.nonzero(seen & ~b.obstacle)):  # every added one is within r king moves of a searched cell
        assert rows.size and np.min(np.maximum(abs(rows - i), abs(cols - j))) <= r
    assert (sighted(b, truth, r + 1).obstacle >= seen).all()
    assert np.array_equal(sighted(b, truth, ALL).obstacle, truth | b.obstacle)
    assert np.array_equal(sighted(b, truth, 0).obstacle, b.obstacle)
    assert sighted(b, truth, r).searched is b.searched  # only obstacles are seen further


def test_parse_sight_and_labels():
    assert parse_sight("0,1, 2,all,1") == [0, 1, 2, ALL]
    for bad in ("x", "-1", "1.5", ","):
        with pytest.raises(ValueError, match="--sight"):
            parse_sight(bad)
    assert [sight_label(s) for s in (0, 1, 3, ALL)] == ["sensed only", "+1 cell", "+3 cells", "whole map"]


def test_sight_0_is_the_bench_binswarm_and_seeing_the_map_changes_the_runs():
    from swarm.planners import PlannerConfig

    trials = [0, 1, 2]
    config = PlannerConfig()
    bench = [run_trial(ROW, "binswarm", t, config)[0]["steps_to_100_all"] for t in trials]
    assert run_sight_batch(ROW, 0, trials, config, 3)["steps"] == bench
    oracle = [run_trial(ROW, "oracle", t, config)[0]["steps_to_100_all"] for t in trials]
    assert run_sight_batch(ROW, "oracle", trials, config, 3)["steps"] == oracle
    assert run_sight_batch(ROW, ALL, trials, config, 3)["steps"] != bench


def _typed(argv: list[str], monkeypatch) -> int:
    """`swarm ARGV`, with sys.argv as typed (the report names the command from it)."""
    monkeypatch.setattr(sys, "argv", ["swarm", *argv])
    return main(argv)


def test_cli_prints_and_writes_the_table(tmp_path, capsys, monkeypatch):
    assert _typed(["bench", "--sight", "0,all", "--rows", "4:20x20", "--trials", "2", "--jobs", "1",
                   "--out", str(tmp_path)], monkeypatch) == 0
    text = capsys.readouterr().out
    assert "x oracle" in text and "whole map" in text and "(the oracle)" in text
    assert (tmp_path / "sight" / "sight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader(open(tmp_path / "sight" / "sight.csv")))
    assert [r["knows"] for r in rows] == ["sensed only", "whole map", "oracle"]
    assert all(r["row"] == "4:20x20" and r["trials"] == "2" for r in rows)
    doc = json.loads((tmp_path / "sight" / "sight.json").read_text())
    assert doc["format"] == "binswarm.bench.sight/1" and doc["command"].startswith("swarm bench --sight 0,all")
    oracle = [r for r in doc["results"] if r["sight"] == "oracle"][0]
    for r in doc["results"]:
        assert r["vs_oracle"] == r["median"] / oracle["median"]


def test_no_plots_writes_no_figure(tmp_path, capsys, monkeypatch):
    assert _typed(["bench", "--sight", "0", "--rows", "4:20x20", "--trials", "1", "--jobs", "1", "--no-plots",
                   "--out", str(tmp_path)], monkeypatch) == 0
    assert (tmp_path / "sight" / "sight.csv").exists() and not (tmp_path / "sight" / "sight.png").exists()
    assert "--no-plots" in json.loads((tmp_path / "sight" / "sight.json").read_text())["command"]


def test_bad_sight_is_one_line_and_exit_2(capsys):
    assert main(["bench", "--sight", "0,far", "--rows", "4:20x20"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'far'" in err[0]
