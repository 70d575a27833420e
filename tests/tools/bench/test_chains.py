"""`swarm bench --chains local`: the tables' rows with local decision chains against the single chain
(tools/bench/chains.py), and the critical path in --swarm and --timing. Small runs only."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys

import numpy as np
import pytest

from swarm.planners import PlannerConfig
from swarm.sim import simulate
from tools.bench import chains
from tools.bench import cli as bench
from world.scenario import build_scenario

ROWS = "3:3,3:4,4:20x20,4:40x20"  # 4:20x20 is Table III N=4's twin: it shares its runs


def _run(argv: list[str]) -> int:
    """`swarm bench ARGV`, with sys.argv as typed (the reports name the command from it)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sys, "argv", ["swarm", "bench", *argv])
        return bench.main(argv)


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def chains_bench(tmp_path_factory):
    out = tmp_path_factory.mktemp("chains")
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = _run(["--chains", "local", "--rows", ROWS, "--trials", "2", "--jobs", "1", "--algorithms", "proposed,bin",
                   "--out", str(out), "--quiet"])
    return rc, out, text.getvalue()


def test_chains_report_per_row(chains_bench):
    rc, out, text = chains_bench
    assert rc == 0
    rows = _read_csv(out / "chains.csv")
    assert tuple(rows[0]) == chains.CSV_COLUMNS
    assert [(r["table"], r["size"], r["robots"], r["algorithm"]) for r in rows] == [
        (t, z, n, a) for t, z, n in (("3", "20x20", "3"), ("3", "20x20", "4"), ("4", "20x20", "4"), ("4", "40x20", "4"))
        for a in ("proposed", "bin")]
    for r in rows:
        n = int(r["robots"])
        assert r["trials"] == "2" and 0 <= int(r["same_paths"]) <= 2
        assert 0 < float(r["cov_single"]) <= 100 and 0 < float(r["cov_local"]) <= 100
        assert float(r["hops_single_median"]) == n  # the paper's chain runs through every robot
        assert 1 <= float(r["hops_local_median"]) <= float(r["hops_local_max"]) <= n
        assert 1 <= float(r["hops_local_mean"]) <= n
        if r["same_paths"] == "2":
            assert float(r["dcov"]) == 0
    bin40 = next(r for r in rows if r["size"] == "40x20" and r["algorithm"] == "bin")
    assert float(bin40["hops_local_median"]) < 4  # bin's separation is 2 cells: robots decide at once
    # the stdout table and the markdown carry the same rows
    assert "single Cov %" in text and "hops local" in text and "Table III" in text and "Table IV" in text
    md = (out / "chains.md").read_text()
    assert "--chains local --rows " + ROWS in md and md.count("| proposed |") == 4 and md.count("| bin |") == 4


def test_chains_json_per_step(chains_bench):
    """Per trial and step: the single chain's hops are N, the local ones the schedule's; twins share runs."""
    _, out, _ = chains_bench
    doc = json.loads((out / "chains.json").read_text())
    assert doc["format"] == chains.CHAINS_FORMAT and doc["config"]["chains"] == "local"
    assert doc["separation"] == {"proposed": 20, "bin": 2}
    by = {(r["row"], r["algorithm"]): r for r in doc["results"]}
    for res in doc["results"]:
        assert [t["trial"] for t in res["per_trial"]] == [0, 1]
        for t in res["per_trial"]:
            assert t["map"] == f"random:{res['size']}:seed={1000 + t['trial']}" and t["seed"] == t["trial"]
            assert t["single"]["hops"] == [res["robots"]] * res["steps"]
            assert len(t["local"]["hops"]) == res["steps"] and all(1 <= h <= res["robots"] for h in t["local"]["hops"])
    # the local run is the simulator's with local chains (its hops are the schedule's)
    t = by[("4:40x20", "bin")]["per_trial"][1]
    scen = build_scenario(t["map"], robots=4, steps=90, seed=1, targets=50)
    ref = simulate(scen, "bin", PlannerConfig(chains="local"))
    assert t["local"]["hops"] == [r.hops for r in ref.records]
    assert t["local"]["cov"] == pytest.approx(ref.result.coverage[-1], abs=1e-12)
    for alg in ("proposed", "bin"):  # Table IV 20x20 has Table III N=4's maps and starts: the same runs
        assert by[("4:20x20", alg)]["per_trial"] == by[("3:4", alg)]["per_trial"]


def test_single_chain_coverage_is_the_tables(chains_bench, tmp_path):
    """The single-chain column is the tables' Cov on the same instances."""
    _, out, _ = chains_bench
    assert _run(["--rows", "3:3", "--trials", "2", "--jobs", "1", "--algorithms", "proposed,bin", "--extend", "1",
                 "--no-plots", "--out", str(tmp_path), "--quiet"]) == 0
    tables = {r["algorithm"]: r["cov_ave"] for r in _read_csv(tmp_path / "table3.csv")}
    ours = {r["algorithm"]: r["cov_single"] for r in _read_csv(out / "chains.csv")
            if (r["table"], r["robots"]) == ("3", "3")}
    assert ours == tables
    assert not (tmp_path / "chains.csv").exists()  # the default tables write no chains report


def test_default_algorithm_is_proposed(tmp_path, capsys):
    assert bench.main(["--chains", "local", "--rows", "3:2", "--trials", "1", "--jobs", "1", "--out", str(tmp_path),
                       "--quiet"]) == 0
    assert [r["algorithm"] for r in _read_csv(tmp_path / "chains.csv")] == ["proposed"]
    assert not (tmp_path / "table3.csv").exists() and not (tmp_path / "bench.json").exists()


@pytest.mark.parametrize("argv, words", [
    (["--chains", "local", "--algorithms", "proposed,frontier"], ("frontier", "--chains local")),
    (["--chains", "local", "--algorithms", "oracle"], ("oracle",)),
    (["--chains", "local", "--extend", "2"], ("--extend", "--chains local")),
    (["--chains", "local", "--trials", "0"], ("--trials",)),
    (["--swarm", "--chains", "local", "--algorithms", "arpso"], ("arpso", "--chains local")),
    (["--timing", "--chains", "local", "--algorithms", "binswarm"], ("binswarm",)),
    (["--sight", "0", "--chains", "local"], ("binswarm",)),
])
def test_algorithms_without_local_chains_are_usage_errors(argv, words, tmp_path, capsys):
    assert bench.main([*argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(w in err for w in words) and "Traceback" not in err, err
    assert not any(tmp_path.iterdir())  # refused before anything ran


def test_mode():
    from swarm.cli import build_parser

    parse = build_parser().parse_args
    assert bench.mode_of(parse(["bench", "--chains", "local"])) == bench.CHAINS
    assert bench.mode_of(parse(["bench", "--chains", "single"])) == bench.TABLES
    assert bench.mode_of(parse(["bench", "--swarm", "--chains", "local"])) == bench.SWARM


def test_timing_reports_the_critical_path(tmp_path):
    for chain in ("single", "local"):
        assert bench.main(["--timing", "--timing-grids", "40x40", "--timing-robots", "4", "--timing-steps", "4",
                           "--algorithms", "proposed,bin", "--chains", chain, "--out", str(tmp_path / chain),
                           "--quiet"]) == 0
        rows = {r["algorithm"]: r for r in _read_csv(tmp_path / chain / "timing.csv")}
        assert {r["chains"] for r in rows.values()} == {chain}
        hops = {a: float(r["hops_median"]) for a, r in rows.items()}
        if chain == "single":
            assert hops == {"proposed": 4, "bin": 4}
        else:
            assert 1 <= hops["proposed"] <= 4 and hops["bin"] < 4


def test_swarm_bench_hops_are_the_critical_path(tmp_path, capsys):
    """A real swarm with local chains: the same paths as `sim` with the same configuration, and the
    hops the in-process schedule's critical path (not the robots alive)."""
    code = bench.main(["--swarm", "--chains", "local", "--swarm-robots", "5", "--swarm-steps", "6", "--swarm-map",
                       "random:40x40:seed=1", "--algorithms", "proposed,bin", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "--chains local" in out
    assert not (tmp_path / "proposed").exists()  # the single chain's files are not replaced
    for alg in ("proposed", "bin"):
        [r] = _read_csv(tmp_path / f"{alg}-local" / "swarm.csv")
        assert r["identical_paths"] == "True" and r["failed"] == "" and r["chains"] == "local"
        ref = simulate(build_scenario("random:40x40:seed=1", robots=5, steps=6, seed=5), alg,
                       PlannerConfig(chains="local"))
        want = float(np.median([s.hops for s in ref.records]))
        assert float(r["chain_hops"]) == want and 1 <= want < 5
        assert float(r["chain_ms_per_hop"]) == pytest.approx(float(r["chain_ms_median_ms"]) / want, abs=2e-3)
        doc = json.loads((tmp_path / f"{alg}-local" / "swarm.json").read_text())
        assert doc["chains"] == "local" and doc["rows"][0]["hops"] == want
        assert "`--chains local`" in (tmp_path / f"{alg}-local" / "swarm.md").read_text()
