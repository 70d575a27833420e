import json

import numpy as np

from swarm.core.metrics import coverage_curve
from world.scenario import build_scenario, default_steps, default_targets
from swarm.sim import simulate
from world.maps import DEFAULT_STARTS_20x20


def test_default_scenario_is_the_papers_setting():
    s = build_scenario()
    assert s.grid.source == "random:20x20:seed=1"
    assert s.robots == 4 and s.steps == 45 and len(s.targets) == 60
    assert s.starts.tolist() == [list(c) for c in DEFAULT_STARTS_20x20]
    assert [default_steps(h, w) for h, w in ((20, 20), (20, 40), (30, 40), (40, 40))] == [45, 90, 135, 180]
    assert default_targets(20, 20) == 60 and default_targets(40, 40) == 50


def test_run_result_json_contract(tmp_path):
    s = build_scenario("random:20x20:seed=3", robots=3, seed=7, steps=12)
    out = simulate(s, "proposed")
    path = tmp_path / "run.json"
    out.result.write(path)
    doc = json.loads(path.read_text())
    assert doc["format"] == "binswarm.run/1"
    assert doc["map"] == {"source": "random:20x20:seed=3", "height": 20, "width": 20}
    assert doc["algorithm"] == "proposed" and doc["seed"] == 7 and doc["steps"] == 12
    assert [r["id"] for r in doc["robots"]] == [0, 1, 2]
    for r, start in zip(doc["robots"], s.starts.tolist()):
        assert len(r["path"]) == 13 and r["path"][0] == start and "died_at" not in r
    assert len(doc["coverage"]) == 13 and doc["targets"] == s.targets.tolist()
    paths = [np.array(r["path"]) for r in doc["robots"]]
    assert np.allclose(doc["coverage"], coverage_curve(paths, (20, 20), 12))
    assert 0 <= doc["targets_found"] <= len(doc["targets"])


def test_same_inputs_same_trajectories():
    s = build_scenario("random:30x20:seed=9", robots=4, seed=11)
    runs = [simulate(s, "proposed").result for _ in range(2)]
    assert runs[0].paths == runs[1].paths and runs[0].coverage == runs[1].coverage
    rebuilt = build_scenario("random:30x20:seed=9", robots=4, seed=11)
    assert simulate(rebuilt, "proposed").result.paths == runs[0].paths


def test_zero_steps():
    s = build_scenario(steps=0)
    r = simulate(s).result
    assert all(len(p) == 1 for p in r.paths) and len(r.coverage) == 1


def test_bin_snapshots_and_coverage_progress():
    s = build_scenario()
    out = simulate(s, snapshot_steps=(10, 45))
    assert set(out.bin_snapshots) == {10, 45}
    Q = out.bin_snapshots[45]
    assert Q.min() >= -0.5 and Q.max() <= 0.4
    cov = out.result.coverage
    assert all(b >= a for a, b in zip(cov, cov[1:])) and cov[-1] > 0.7


def test_bin_rebuilt_from_paths_equals_the_robots_bin():
    from swarm.planners import PlannerConfig
    from swarm.sim import bin_snapshots_from_paths

    s = build_scenario("random:20x20:seed=2", robots=3, seed=4, steps=20)
    out = simulate(s, snapshot_steps=(0, 7, 20))
    rebuilt = bin_snapshots_from_paths(s.grid.obstacles, out.result.path_arrays(), PlannerConfig(), (0, 7, 20))
    for k, Q in out.bin_snapshots.items():
        assert np.array_equal(rebuilt[k], Q)


class _Log:
    """An observer that notes every hook (swarm.sim.Observer's protocol, without subclassing it)."""

    def __init__(self, stop_at: int | None = None) -> None:
        self.events: list[tuple] = []
        self.stop_at = stop_at

    def start(self, part, step, robot=None):
        self.events.append(("start", part, step, robot))

    def end(self, part, step, robot=None):
        self.events.append(("end", part, step, robot))

    def stop(self, steps, coverage):
        return steps == self.stop_at


def test_observer_sees_every_part_in_order_and_changes_nothing():
    from swarm.sim import DECISIONS, SETUP, TURN, UPDATE

    s = build_scenario("random:20x20:seed=2", robots=3, seed=4, steps=5)
    log = _Log()
    out = simulate(s, "proposed", observer=log)
    assert out.result.paths == simulate(s, "proposed").result.paths
    assert log.events[:4] == [("start", SETUP, 0, None), ("end", SETUP, 0, None),
                              ("start", UPDATE, 0, None), ("end", UPDATE, 0, None)]
    for step, record in enumerate(out.records):  # then per step: the chain, each turn in order, the update
        turns = [e for rid in record.order for e in (("start", TURN, step, rid), ("end", TURN, step, rid))]
        expected = [("start", DECISIONS, step, None), *turns, ("end", DECISIONS, step, None),
                    ("start", UPDATE, step + 1, None), ("end", UPDATE, step + 1, None)]
        at = 4 + step * len(expected)
        assert log.events[at:at + len(expected)] == expected
    assert len(log.events) == 4 + 5 * (2 + 2 * 3 + 2)


def test_observer_can_end_a_run_early():
    s = build_scenario("random:20x20:seed=2", robots=3, seed=4, steps=20)
    full = simulate(s, "proposed").result
    cut = simulate(s, "proposed", observer=_Log(stop_at=7)).result
    assert cut.coverage == full.coverage[:8] and cut.paths == [p[:8] for p in full.paths]
