"""Tests of `swarm bench` (tools/bench.py) and the paper's numbers (tools/paper.py).

Small runs only (2 trials, one row per table, the fast algorithms and the oracle); benchmarks are
not tests, so nothing here asserts a timing.
"""

from __future__ import annotations

import argparse
import csv
import json

import numpy as np
import pytest

from tools import paper
from tools.bench import tables as bench

ALGS = ["proposed", "bin", "random", "oracle"]
ROWS = "3:4,4:40x20"


def _args(**kw) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args([])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


@pytest.fixture(scope="module")
def small_bench(tmp_path_factory):
    """One pool run (jobs=2, spawn) of two rows x four algorithms x two trials."""
    out = tmp_path_factory.mktemp("bench")
    args = _args(trials=2, jobs=2, chunk=1, rows=ROWS, algorithms=",".join(ALGS), out=str(out), quiet=True)
    rc = bench.run(args)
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


def test_rows_of_the_tables():
    t3 = bench.table_rows(3)
    assert [(r.size, r.steps, r.robots, r.targets) for r in t3] == [("20x20", 45, n, 60) for n in (2, 3, 4, 5)]
    t4 = bench.table_rows(4)
    assert [(r.width, r.height, r.steps, r.robots, r.targets) for r in t4] == [
        (20, 20, 45, 4, 50), (40, 20, 90, 4, 50), (40, 30, 135, 4, 50), (40, 40, 180, 4, 50)]
    assert t4[1].map_spec(7) == "random:40x20:seed=1007"
    assert [r.row_id for r in bench.select_rows([3, 4], ["3:4", "4:40x20"])] == ["3:4", "4:40x20"]
    with pytest.raises(bench.BenchError):
        bench.select_rows([3], ["4:40x20"])


def test_defaults():
    args = _args()
    assert args.trials == 50 and args.tables == "3,4" and args.out == "out/bench" and args.extend == 3
    assert args.jobs is None and args.algorithms is None and not args.timing
    from swarm.planners import ALGORITHMS

    assert bench.resolve_algorithms(None, ALGORITHMS) == list(ALGORITHMS) and len(ALGORITHMS) == 8
    assert {"binswarm", "frontier", "proposed", "oracle"} <= set(ALGORITHMS)


# --------------------------------------------------------------------------- the tables


def test_bench_writes_all_files(small_bench, capsys):
    rc, out = small_bench
    assert rc == 0
    for name in ("table3.csv", "table4.csv", "bench.json", "tables.md", "fig7_table3.png", "fig7_table4.png"):
        assert (out / name).is_file(), name
    for name in ("fig7_table3.png", "fig7_table4.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    t3 = _read_csv(out / "table3.csv")
    assert tuple(t3[0].keys()) == bench.CSV_COLUMNS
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
    assert doc["format"] == bench.FORMAT and doc["runs"] == 2 * len(ALGS) * 2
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
    args = _args(trials=2, jobs=1, rows="3:4", algorithms="proposed,random", out=str(tmp_path), quiet=True,
                 no_plots=True)
    assert bench.run(args) == 0
    inline = json.loads((tmp_path / "bench.json").read_text())
    for res in inline["results"]:
        ref = next(r for r in pooled["results"] if r["row"] == res["row"] and r["algorithm"] == res["algorithm"])
        assert [t["coverage"] for t in res["per_trial"]] == [t["coverage"] for t in ref["per_trial"]]
        assert [t["targets_found"] for t in res["per_trial"]] == [t["targets_found"] for t in ref["per_trial"]]
    assert not (tmp_path / "fig7_table3.png").exists() and not (tmp_path / "table4.csv").exists()


def test_budget_blind_planners_run_once_and_the_oracle_twice_when_needed():
    row = bench.table_rows(3)[0]  # 20x20, N = 2, 45 steps: too few for the oracle to search everything
    rec, m = bench.run_trial(row, "oracle", 0)
    assert rec["runs"] == 2 and rec["planner_info"]["budget_mode"]
    assert rec["steps_to_100_all"] is not None and rec["steps_to_100_all"] > row.steps
    assert m.cov == pytest.approx(rec["planner_info"]["covered_by_budget"] / 400)
    rec4, _ = bench.run_trial(bench.table_rows(3)[2], "oracle", 0)  # N = 4: done within the limit
    assert rec4["runs"] == 1 and rec4["steps_to_100_all"] <= 45 and rec4["cov"] == 1.0
    plain, _ = bench.run_trial(row, "frontier", 0)
    assert plain["runs"] == 1 and plain["setup_ms"] == 0


def test_rows_sharing_maps_share_runs():
    """Table III N = 4 and Table IV 20x20 differ only in the number of targets, which no planner
    sees: one simulation serves both, and each row's Suc comes from its own targets."""
    from swarm.planners import ALGORITHMS

    row3 = next(r for r in bench.table_rows(3) if r.robots == 4)
    row4 = next(r for r in bench.table_rows(4) if r.size == "20x20")
    assert [(r.row_id, [t.row_id for t in tw]) for r, tw in bench.twin_groups([row3, row4])] == [("3:4", ["4:20x20"])]
    for alg in ALGORITHMS:
        rec3, _, twins = bench.run_trials(row3, alg, 1, twins=[row4])
        shared, m = twins["4:20x20"]
        alone, m4 = bench.run_trial(row4, alg, 1)
        assert shared["coverage"] == alone["coverage"] == rec3["coverage"], alg
        assert shared["targets"] == alone["targets"] != rec3["targets"]
        assert shared["suc"] == alone["suc"] == m.suc == m4.suc and shared["same_run_as"] == "3:4"
        assert shared["steps_to_100_all"] == alone["steps_to_100_all"]


def test_extended_run_matches_simulate_up_to_where_it_stops():
    from world.scenario import build_scenario
    from swarm.sim import simulate

    scen = build_scenario("random:16x16:seed=4", robots=4, steps=120, seed=2)
    ref = simulate(scen, "frontier").result
    t = bench.timed_run(scen, "frontier", stop_covered_after=10)
    k = len(t["coverage"]) - 1
    assert t["coverage"][-1] == 1.0 and k < 120 and ref.coverage[k - 1] < 1.0
    assert t["coverage"] == ref.coverage[:k + 1]
    assert t["paths"] == [p[:k + 1] for p in ref.paths]


def test_timed_planner_does_not_change_the_run():
    from world.scenario import build_scenario
    from swarm.sim import simulate

    row = bench.table_rows(3)[0]
    rec, _ = bench.run_trial(row, "proposed", 3)
    scen = build_scenario(row.map_spec(3), robots=row.robots, steps=row.steps, seed=3, targets=row.targets)
    plain = simulate(scen, "proposed").result
    assert rec["coverage"] == [round(x, 6) for x in plain.coverage]
    assert rec["targets_found"] == plain.targets_found
    assert rec["decisions"] == row.robots * row.steps


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kw, word", [
    ({"trials": 0}, "--trials"),
    ({"trials": -3}, "--trials"),
    ({"jobs": 0}, "--jobs"),
    ({"algorithms": "proposed,nonesuch"}, "nonesuch"),
    ({"tables": "5"}, "table"),
    ({"tables": "x"}, "--tables"),
    ({"rows": "3:9"}, "--rows"),
    ({"chunk": 0}, "--chunk"),
    ({"extend": 0}, "--extend"),
    ({"timing": True, "timing_grids": "20by20"}, "--timing-grids"),
    ({"timing": True, "timing_steps": 0}, "--timing-steps"),
    ({"timing": True, "algorithms": "nonesuch"}, "nonesuch"),
    ({"swarm": True, "algorithms": "oracle"}, "ground truth"),
])
def test_bad_input_exit_code_2(kw, word, tmp_path, capsys):
    kw.setdefault("out", str(tmp_path))
    assert bench.run(_args(quiet=True, **kw)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and "Traceback" not in err


def test_bad_input_via_argv(tmp_path, capsys):
    assert bench.main(["--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials" in capsys.readouterr().err


def test_namespace_without_all_options(tmp_path, capsys):
    """run() fills options a hand-made Namespace leaves out (e.g. `run(Namespace(trials=0))`)."""
    assert bench.run(argparse.Namespace(trials=0)) == 2


# --------------------------------------------------------------------------- timing


def test_timed_run_reproduces_simulate():
    from world.scenario import build_scenario
    from swarm.sim import simulate

    scen = build_scenario("random:20x20:seed=1000", robots=3, steps=12, seed=5)
    for alg in ("proposed", "dmpc"):
        t = bench.timed_run(scen, alg)
        ref = simulate(scen, alg).result
        assert t["coverage"] == ref.coverage and t["paths"] == ref.paths
        assert len(t["decision_s"]) == 3 * 12 and len(t["step_s"]) == 12
        assert all(s >= c for s, c in zip(t["step_s"], t["chain_s"]))


def test_timing_combos_skip_crowded_maps():
    kept, skipped = bench.timing_combos([(20, 20), (40, 40)], [2, 50])
    assert (20, 20, 50) in skipped and (40, 40, 50) in kept and (20, 20, 2) in kept


def test_timing_mode_writes_files(tmp_path, capsys):
    args = _args(timing=True, timing_grids="20x20,8x8", timing_robots="2,4", timing_steps=4,
                 algorithms="proposed,bin", out=str(tmp_path), quiet=True)
    assert bench.run(args) == 0
    text = capsys.readouterr().out
    assert "6.7 ms" in text and "skipped" in text  # 8x8 with 4 robots: 36 > 64/2 cells
    rows = _read_csv(tmp_path / "timing.csv")
    assert tuple(rows[0].keys()) == bench.TIMING_CSV_COLUMNS
    assert {(r["algorithm"], r["grid"], r["robots"]) for r in rows} == {
        (a, g, n) for a in ("proposed", "bin") for g, n in (("20x20", "2"), ("20x20", "4"), ("8x8", "2"))}
    for r in rows:
        assert float(r["robot_median_ms"]) > 0 and float(r["step_median_ms"]) > 0
        assert float(r["robot_p95_ms"]) >= float(r["robot_median_ms"])
        assert int(r["decisions"]) == 4 * int(r["robots"])
    doc = json.loads((tmp_path / "timing.json").read_text())
    assert doc["format"] == bench.TIMING_FORMAT and doc["paper_robot_ms"] == 6.7
    assert doc["skipped"] == [{"grid": "8x8", "robots": 4}]


def test_cli_wires_bench(tmp_path, capsys):
    cli = pytest.importorskip("swarm.cli")
    if not hasattr(cli, "main"):
        pytest.skip("swarm.cli has no main()")
    assert cli.main(["bench", "--trials", "0", "--out", str(tmp_path)]) == 2
