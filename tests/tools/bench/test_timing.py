"""`swarm bench --timing` (tools/bench/timing.py); benchmarks are not tests: no timing is asserted."""

from __future__ import annotations

import csv
import json

import pytest

from tools.bench import cli as bench
from tools.bench import timing


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_timing_combos_skip_crowded_maps():
    kept, skipped = timing.timing_combos([(20, 20), (40, 40)], [2, 50])
    assert (20, 20, 50) in skipped and (40, 40, 50) in kept and (20, 20, 2) in kept


def test_ms_stats():
    s = timing.ms_stats([0.001, 0.003, 0.002])
    assert s["median"] == pytest.approx(2.0) and s["mean"] == pytest.approx(2.0) and 2.0 < s["p95"] <= 3.0
    assert s["n"] == 3
    assert timing.ms_stats([])["n"] == 0


def test_timing_mode_writes_files(tmp_path, capsys):
    assert bench.main(["--timing", "--timing-grids", "20x20,8x8", "--timing-robots", "2,4", "--timing-steps", "4",
                       "--algorithms", "proposed,bin", "--out", str(tmp_path), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "6.7 ms" in text and "skipped" in text  # 8x8 with 4 robots: 36 > 64/2 cells
    rows = _read_csv(tmp_path / "timing.csv")
    assert tuple(rows[0].keys()) == timing.TIMING_CSV_COLUMNS
    assert {(r["algorithm"], r["grid"], r["robots"]) for r in rows} == {
        (a, g, n) for a in ("proposed", "bin") for g, n in (("20x20", "2"), ("20x20", "4"), ("8x8", "2"))}
    for r in rows:
        assert float(r["robot_median_ms"]) > 0 and float(r["step_median_ms"]) > 0
        assert float(r["robot_p95_ms"]) >= float(r["robot_median_ms"])
        assert int(r["decisions"]) == 4 * int(r["robots"])
    doc = json.loads((tmp_path / "timing.json").read_text())
    assert doc["format"] == timing.TIMING_FORMAT and doc["paper_robot_ms"] == 6.7
    assert doc["skipped"] == [{"grid": "8x8", "robots": 4}]


def test_timing_covers_256_robots_on_200x200():
    kept, skipped = timing.timing_combos([(40, 40), (200, 200)], [4, 50, 128, 256])
    assert (200, 200, 256) in kept and (200, 200, 128) in kept and (40, 40, 50) in kept
    assert skipped == [(40, 40, 128), (40, 40, 256)]  # 9 * 128 cells of windows > 1600 / 2


def test_timing_runs_planner_options(tmp_path):
    assert bench.main(["--timing", "--timing-grids", "20x20", "--timing-robots", "3", "--timing-steps", "3",
                       "--set", "proposed.vbin=local", "--out", str(tmp_path), "--quiet"]) == 0
    doc = json.loads((tmp_path / "timing.json").read_text())
    assert doc["config"]["options"] == {"proposed": {"vbin": "local"}}
    assert doc["results"][0]["decisions"] == 9
