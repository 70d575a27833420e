"""One trial, timed through the simulator's observer hooks (tools/bench/trials.py)."""

from __future__ import annotations

import pytest

from swarm.sim import simulate
from tools.bench.rows import table_rows
from tools.bench.trials import Stopwatch, run_tasks, run_trial, run_trials, timed_run
from world.scenario import build_scenario


def test_budget_blind_planners_run_once_and_the_oracle_twice_when_needed():
    row = table_rows(3)[0]  # 20x20, N = 2, 45 steps: too few for the oracle to search everything
    rec, m = run_trial(row, "oracle", 0)
    assert rec["runs"] == 2 and rec["planner_info"]["budget_mode"]
    assert rec["steps_to_100_all"] is not None and rec["steps_to_100_all"] > row.steps
    assert m.cov == pytest.approx(rec["planner_info"]["covered_by_budget"] / 400)
    rec4, _ = run_trial(table_rows(3)[2], "oracle", 0)  # N = 4: done within the limit
    assert rec4["runs"] == 1 and rec4["steps_to_100_all"] <= 45 and rec4["cov"] == 1.0
    plain, _ = run_trial(row, "frontier", 0)
    assert plain["runs"] == 1 and plain["setup_ms"] == 0


def test_rows_sharing_maps_share_runs():
    """Table III N = 4 and Table IV 20x20 differ only in the number of targets, which no planner
    sees: one simulation serves both, and each row's Suc comes from its own targets."""
    from swarm.planners import ALGORITHMS

    row3 = next(r for r in table_rows(3) if r.robots == 4)
    row4 = next(r for r in table_rows(4) if r.size == "20x20")
    for alg in ALGORITHMS:
        rec3, _, twins = run_trials(row3, alg, 1, twins=[row4])
        shared, m = twins["4:20x20"]
        alone, m4 = run_trial(row4, alg, 1)
        assert shared["coverage"] == alone["coverage"] == rec3["coverage"], alg
        assert shared["targets"] == alone["targets"] != rec3["targets"]
        assert shared["suc"] == alone["suc"] == m.suc == m4.suc and shared["same_run_as"] == "3:4"
        assert shared["steps_to_100_all"] == alone["steps_to_100_all"]


def test_extended_run_matches_simulate_up_to_where_it_stops():
    scen = build_scenario("random:16x16:seed=4", robots=4, steps=120, seed=2)
    ref = simulate(scen, "frontier").result
    t = timed_run(scen, "frontier", stop_covered_after=10)
    k = len(t["coverage"]) - 1
    assert t["coverage"][-1] == 1.0 and k < 120 and ref.coverage[k - 1] < 1.0
    assert t["coverage"] == ref.coverage[:k + 1]
    assert t["paths"] == [p[:k + 1] for p in ref.paths]


def test_timing_does_not_change_the_run():
    row = table_rows(3)[0]
    rec, _ = run_trial(row, "proposed", 3)
    scen = build_scenario(row.map_spec(3), robots=row.robots, steps=row.steps, seed=3, targets=row.targets)
    plain = simulate(scen, "proposed").result
    assert rec["coverage"] == [round(x, 6) for x in plain.coverage]
    assert rec["targets_found"] == plain.targets_found
    assert rec["decisions"] == row.robots * row.steps


def test_timed_run_reproduces_simulate():
    scen = build_scenario("random:20x20:seed=1000", robots=3, steps=12, seed=5)
    for alg in ("proposed", "dmpc"):
        t = timed_run(scen, alg)
        ref = simulate(scen, alg).result
        assert t["coverage"] == ref.coverage and t["paths"] == ref.paths
        assert len(t["decision_s"]) == 3 * 12 and len(t["step_s"]) == 12
        assert all(s >= c for s, c in zip(t["step_s"], t["chain_s"]))
        assert len(t["share_s"]) == 12 and t["setup_s"] == 0.0


def test_stopwatch_times_every_part_and_stops_once_all_is_searched():
    scen = build_scenario("random:16x16:seed=4", robots=4, steps=120, seed=2)
    watch = Stopwatch(stop_covered_after=10)
    out = simulate(scen, "frontier", observer=watch)
    k = len(out.result.coverage) - 1
    assert out.result.coverage[-1] == 1.0 and k < 120
    s = watch.seconds
    assert len(s["setup"]) == 1 and len(s["decisions"]) == k and len(s["update"]) == k + 1
    assert len(s["turn"]) == 4 * k and all(x >= 0 for part in s.values() for x in part)
    assert sum(s["turn"]) <= sum(s["decisions"])


def _square(x: int) -> int:
    return x * x


@pytest.mark.parametrize("jobs", [1, 2])
def test_run_tasks_in_process_and_in_a_pool(jobs):
    assert sorted(run_tasks(_square, [(k, (k,)) for k in range(4)], jobs)) == [(0, 0), (1, 1), (2, 4), (3, 9)]
