"""Tests of `swarm bench`'s tables (tools/bench/tables.py) and the paper's numbers (tools/paper.py).

Small runs only (2 trials, one row per table, the fast algorithms and the oracle); benchmarks are
not tests, so nothing here asserts a timing.
"""

from __future__ import annotations

import csv
import json
import sys

import numpy as np
import pytest

from tools import paper
from tools.bench import cli as bench
from tools.bench import tables

ALGS = ["proposed", "bin", "random", "oracle"]
ROWS = "3:4,4:40x20"


def _run(argv: list[str]) -> int:
    """`swarm bench ARGV`, with sys.argv as typed (the reports name the command from it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["swarm", "bench", *argv])
        return bench.main(argv)


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    """One pool run (jobs=2, spawn) of two rows x four algorithms x two trials."""
    out = tmp_path_factory.mktemp("bench")
    rc = _run(["--trials", "2", "--jobs", "2", "--chunk", "1", "--rows", ROWS, "--algorithms", ",".join(ALGS),
               "--extend", "3", "--out", str(out), "--quiet"])
    return rc, out


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------- paper data


def test_paper_numbers_match_spec():
    assert paper.TABLE3[5]["proposed"] == paper.PaperResult(99.76, 0.0080, 99.50)
    assert paper.TABLE3[2]["dmpc"] == paper.PaperResult(71.87, 0.0739, 80.95)
    assert paper.TABLE4[(40, 30)][0] == 135
    assert paper.TABLE4[(40, 40)][1]["arpso"] == paper.PaperResult(88.40, 0.0478, 89.62)
    assert paper.paper_result(4, (20, 20), "bin") == paper.PaperResult(93.80, 0.0409, 92.56)
    assert paper.paper_result(3, 4, "frontier") is None
    assert paper.paper_result(3, 4, "random") is None
    assert paper.paper_result(4, (10, 10), "proposed") is None
    for table in (paper.TABLE3, {k: v for k, (_, v) in paper.TABLE4.items()}):
        for entry in table.values():
            assert set(entry) == set(paper.PAPER_ALGORITHMS)
    assert paper.PAPER_DECISION_MS == 6.7


# --------------------------------------------------------------------------- the tables


def test_bench_writes_all_files(small_bench, capsys):
    rc, out = small_bench
    assert rc == 0
    for name in ("table3.csv", "table4.csv", "bench.json", "tables.md", "fig7_table3.png", "fig7_table4.png"):
        assert (out / name).is_file(), name
    for name in ("fig7_table3.png", "fig7_table4.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t3 = _read_csv(out / "table3.csv")
    assert tuple(t3[0].keys()) == tables.CSV_COLUMNS
    assert [(r["size"], r["robots"], r["algorithm"]) for r in t3] == [("20x20", "4", a) for a in ALGS]
    t4 = _read_csv(out / "table4.csv")
    assert [(r["size"], r["steps"], r["algorithm"]) for r in t4] == [("40x20", "90", a) for a in ALGS]
    for r in t3 + t4:
        assert r["trials"] == "2"
        assert 0 < float(r["cov_ave"]) <= 100 and 0 < float(r["suc_ave"]) <= 100
        assert 0 <= float(r["std"]) < 1
        assert float(r["decision_ms"]) > 0
    md = (out / "tables.md").read_text()
    assert "swarm bench" in md and "--rows 3:4,4:40x20" in md and "--trials 2" in md and "--extend 3" in md
    assert "steps to 100 % of all cells" in md
    assert "Table III side by side" in md and "| proposed Cov % | proposed steps to 100 % | oracle Cov %" in md


def test_steps_to_100_columns(small_bench):
    """Runs go on to 3x the limit: steps to 100 % of all cells (median, mean, n) beside the
    free-coverage ones, and the oracle gets there first."""
    _, out = small_bench
    for name, steps in (("table3.csv", 45), ("table4.csv", 90)):
        rows = {r["algorithm"]: r for r in _read_csv(out / name)}
        for r in rows.values():
            assert r["extended_steps"] == str(3 * steps)
            n = int(r["reached100_all"])
            assert 0 <= n <= 2 and (r["steps100_all_median"] == "") == (n == 0) == (r["steps100_all_mean"] == "")
        oracle = rows["oracle"]
        assert oracle["reached100_all"] == "2" and float(oracle["cov_ave"]) > float(rows["proposed"]["cov_ave"])
        assert rows["random"]["reached100_all"] == "0"
        for other in ("proposed", "bin"):
            if rows[other]["steps100_all_median"]:
                assert float(oracle["steps100_all_median"]) <= float(rows[other]["steps100_all_median"])
        assert float(oracle["setup_ms"]) > 0 and rows["proposed"]["setup_ms"] == ""
    doc = json.loads((out / "bench.json").read_text())
    for res in doc["results"]:
        for t in res["per_trial"]:
            assert t["extended_steps"] == 3 * res["steps"] and res["steps"] <= t["steps_run"] <= 3 * res["steps"]
            if t["steps_to_100_all"] is not None:  # stopped as soon as everything was searched
                assert t["steps_run"] == max(res["steps"], t["steps_to_100_all"])
                assert t["steps_to_100"] is not None and t["steps_to_100"] <= t["steps_to_100_all"]
            else:
                assert t["steps_run"] == 3 * res["steps"]
            assert t["decisions"] == res["robots"] * res["steps"]
        if res["algorithm"] == "oracle":
            assert all(t["planner_info"]["budget"] == res["steps"] for t in res["per_trial"])


def test_paper_numbers_on_the_right_rows(small_bench):
    _, out = small_bench
    t3 = {r["algorithm"]: r for r in _read_csv(out / "table3.csv")}
    assert (t3["proposed"]["paper_cov"], t3["proposed"]["paper_std"], t3["proposed"]["paper_suc"]) == \
        ("98.04", "0.0168", "97.45")
    assert t3["bin"]["paper_cov"] == "93.52"
    assert t3["random"]["paper_cov"] == t3["random"]["paper_std"] == t3["random"]["paper_suc"] == ""
    t4 = {r["algorithm"]: r for r in _read_csv(out / "table4.csv")}
    assert (t4["proposed"]["paper_cov"], t4["proposed"]["paper_suc"]) == ("97.79", "97.44")
    assert t4["bin"]["paper_std"] == "0.0530"


def test_json_records_same_instances_for_every_algorithm(small_bench):
    _, out = small_bench
    doc = json.loads((out / "bench.json").read_text())
    assert doc["format"] == tables.FORMAT and doc["runs"] == 2 * len(ALGS) * 2
    assert doc["algorithms"] == ALGS and doc["trials"] == 2
    by_row: dict[str, list] = {}
    for res in doc["results"]:
        by_row.setdefault(res["row"], []).append(res)
        trials = res["per_trial"]
        assert [t["trial"] for t in trials] == [0, 1]
        for t in trials:
            assert len(t["coverage"]) == res["steps"] + 1
            assert t["cov"] == pytest.approx(t["coverage"][-1], abs=1e-6)
            assert t["map"] == f"random:{res['size']}:seed={1000 + t['trial']}" and t["seed"] == t["trial"]
            assert len(t["starts"]) == res["robots"] and len(t["targets"]) == res["targets"]
        cov = np.mean([t["cov"] for t in trials])
        assert res["cov_ave"] == pytest.approx(100 * cov)
        assert res["std"] == pytest.approx(np.std([t["cov"] for t in trials], ddof=1))
    assert set(by_row) == {"3:4", "4:40x20"}
    for results in by_row.values():
        assert [r["algorithm"] for r in results] == ALGS
        inst = [[(t["map"], t["seed"], t["starts"], t["targets"]) for t in r["per_trial"]] for r in results]
        assert all(i == inst[0] for i in inst)
    # Table III N=4 and Table IV 20x20 share maps and starts, not the target count
    assert by_row["3:4"][0]["targets"] == 60 and by_row["4:40x20"][0]["targets"] == 50


def test_in_process_matches_pool(small_bench, tmp_path):
    _, out = small_bench
    pooled = json.loads((out / "bench.json").read_text())
    assert _run(["--trials", "2", "--jobs", "1", "--rows", "3:4", "--algorithms", "proposed,random",
                 "--out", str(tmp_path), "--quiet", "--no-plots"]) == 0
    inline = json.loads((tmp_path / "bench.json").read_text())
    for res in inline["results"]:
        ref = next(r for r in pooled["results"] if r["row"] == res["row"] and r["algorithm"] == res["algorithm"])
        assert [t["coverage"] for t in res["per_trial"]] == [t["coverage"] for t in ref["per_trial"]]
        assert [t["targets_found"] for t in res["per_trial"]] == [t["targets_found"] for t in ref["per_trial"]]
    assert not (tmp_path / "fig7_table3.png").exists() and not (tmp_path / "table4.csv").exists()
