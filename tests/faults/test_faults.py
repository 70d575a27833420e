"""Faults in a real swarm: every run finishes, stays legal, keeps most of the clean run's
coverage, leaves no process behind, and its recording reads and holds every input a decision
was made on (`swarm replay --verify` re-runs them all)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.core.metrics import coverage_curve
from tools.analyse import analyse_file
from tools.recording import read_recording
from tools.replay import verify

SCENARIO = ["--map", "random:20x20:seed=4", "--robots", "4", "--seed", "3", "--steps", "30"]
#: For faults whose recovery takes longer than a short run lasts (a process start is ~0.5 s).
LONG = ["--map", "random:40x40:seed=4", "--robots", "4", "--seed", "3", "--steps", "250"]
#: How much coverage a fault may cost against the clean run (fraction of all cells).
BOUND = {"kill:robot1@10": 0.15, "kill:world@12": 0.0, "drop:vbin:0.3": 0.12,
         "delay:vbin:400": 0.15}


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    from tests.conftest import Swarm

    s = Swarm(tmp_path_factory.mktemp("clean"))
    try:
        code, _, err, doc = s.launch(*SCENARIO, "--deadline", "4", "--no-record")
        assert code == 0, err[-2000:]
        yield doc
    finally:
        assert not s.cleanup()


def assert_legal(doc: dict, obstacles: np.ndarray) -> None:
    """Moves of at most one cell, never onto obstacles or a cell another robot holds, no swaps;
    the coverage recomputed from the paths equals the reported one."""
    h, w = obstacles.shape
    paths = [np.array(r["path"]) for r in doc["robots"]]
    steps = doc["steps"]
    for k in range(steps + 1):
        cells = {}
        for i, p in enumerate(paths):
            cell = tuple(p[min(k, len(p) - 1)])  # a dead robot's body stays where it died
            assert 0 <= cell[0] < h and 0 <= cell[1] < w and not obstacles[cell]
            assert cell not in cells, f"robots {cells.get(cell)} and {i} share {cell} at step {k}"
            cells[cell] = i
            if 0 < k < len(p):
                assert np.abs(p[k] - p[k - 1]).max() <= 1
    for k in range(1, steps + 1):
        for i, a in enumerate(paths):
            for j, b in enumerate(paths[i + 1:], i + 1):
                if k < len(a) and k < len(b):
                    assert not (tuple(a[k]) == tuple(b[k - 1]) and tuple(b[k]) == tuple(a[k - 1]) and
                                tuple(a[k]) != tuple(a[k - 1])), f"robots {i} and {j} swapped at step {k}"
    assert coverage_curve(paths, obstacles.shape, steps).tolist() == doc["coverage"]


def run_fault(swarm_runner, spec: str, *extra: str) -> tuple[dict, str, object]:
    mcap = swarm_runner.tmp / "run.mcap"
    code, _, err, doc = swarm_runner.launch(*SCENARIO, "--record", str(mcap), "--fault", spec, *extra, timeout=90)
    assert code == 0, err[-3000:]
    return doc, err, mcap


def check(doc: dict, clean: dict, spec: str, mcap) -> None:
    from world.maps import load_map

    assert doc["steps"] == 30 and len(doc["coverage"]) == 31
    assert_legal(doc, load_map("random:20x20:seed=4").obstacles)
    assert doc["coverage"][-1] >= clean["coverage"][-1] - BOUND[spec], (doc["coverage"][-1], clean["coverage"][-1])
    rec = read_recording(mcap)
    assert rec.records
    a = analyse_file(mcap)
    assert a.doc["steps"] == 30 and a.doc["coverage"] == doc["coverage"]
    assert_verifies(mcap)


def assert_verifies(mcap) -> list[tuple[int, int]]:
    """Every recorded decision re-runs to the recorded move and token; returns the (step, robot)
    turns gone around (robots that made no move)."""
    v = verify(read_recording(mcap))
    assert v.ok, v.mismatches[:5]
    return v.skipped


def test_robot_death(swarm_runner, clean):
    doc, err, mcap = run_fault(swarm_runner, "kill:robot1@10")
    check(doc, clean, "kill:robot1@10", mcap)
    dead = doc["robots"][1]
    # the supervisor kills it when it hears of step 10; by then the swarm may be a step or two
    # further (the swarm does not wait for the supervisor, which hears of steps late on a busy machine)
    assert 9 <= dead["died_at"] <= 12 and len(dead["path"]) == dead["died_at"] + 1
    assert all("died_at" not in r for i, r in enumerate(doc["robots"]) if i != 1)
    assert "robot1 died" in err
    # the turn it never took is the only one missing: its observation of that step (which the
    # others fetched from the world) and the token the next robot took over are in the recording
    assert [r for _, r in assert_verifies(mcap)] == [1]


def test_robot_freeze(swarm_runner):
    """A 1.5 s freeze in a run long enough to see the robot come back (~25 ms per step)."""
    from world.maps import load_map

    scenario = LONG
    code, _, err, clean = swarm_runner.launch(*scenario, "--no-record", timeout=90)
    assert code == 0, err[-2000:]
    mcap = swarm_runner.tmp / "frozen.mcap"
    code, _, err, doc = swarm_runner.launch(*scenario, "--record", str(mcap), "--fault", "stop:robot2@5:1.5s",
                                            timeout=90)
    assert code == 0, err[-3000:]
    assert_legal(doc, load_map("random:40x40:seed=4").obstacles)
    assert doc["coverage"][-1] >= clean["coverage"][-1] - 0.10
    frozen = doc["robots"][2]
    assert "died_at" not in frozen and len(frozen["path"]) == 251  # it came back and finished
    assert "is back" in err and "resynchronised" in err
    path = np.array(frozen["path"])
    assert (np.abs(np.diff(path[-50:], axis=0)).max(axis=1) > 0).any()  # moving again after the freeze
    assert analyse_file(mcap).doc["coverage"] == doc["coverage"]
    assert_verifies(mcap)  # resynchronised on the state the world served, which is recorded


def test_robot_restart(swarm_runner):
    """Long enough (250 steps of 40x40) for the fresh process to start and rejoin."""
    from world.maps import load_map

    mcap = swarm_runner.tmp / "restart.mcap"
    code, _, err, doc = swarm_runner.launch(*LONG, "--record", str(mcap), "--fault", "restart:robot0@10", timeout=90)
    assert code == 0, err[-3000:]
    assert_legal(doc, load_map("random:40x40:seed=4").obstacles)
    assert "died_at" not in doc["robots"][0] and "resynchronised" in err
    path = np.array(doc["robots"][0]["path"])
    assert len(path) == 251 and (np.abs(np.diff(path[-50:], axis=0)).max(axis=1) > 0).any()
    assert analyse_file(mcap).doc["coverage"] == doc["coverage"]
    assert_verifies(mcap)  # the new process: the world's state and an empty planner memory


@pytest.mark.parametrize("spec", ["stop:robot2@5:1.5s", "restart:robot0@10"])
def test_binswarm_recordings_verify_across_a_freeze_and_a_restart(swarm_runner, spec):
    """binswarm keeps its plan in the planner memory: a frozen robot still has it when it
    resumes, a restarted one starts without it, and verify must tell the two apart (by the
    sender's sequence numbers, not by liveliness: a 1.5 s freeze outlasts the 1 s lease too).
    600 steps: at about 10 ms a step, 250 of them could end before a fresh binswarm process (imports,
    its compiled kernels, a TLS session) was back to resynchronise."""
    mcap = swarm_runner.tmp / "binswarm.mcap"
    code, _, err, doc = swarm_runner.launch(*LONG[:-1], "600", "--algorithm", "binswarm", "--deadline", "1", "--record", str(mcap),
                                            "--fault", spec, timeout=90)
    assert code == 0, err[-3000:]
    assert "resynchronised" in err
    assert_verifies(mcap)


def test_world_restart(swarm_runner, clean):
    doc, err, mcap = run_fault(swarm_runner, "kill:world@12")
    check(doc, clean, "kill:world@12", mcap)
    assert "restarting it from its snapshot" in err


def test_recorder_restart_loses_nothing(swarm_runner, tmp_path, step=40):
    """Long enough (250 steps of 40x40) for the new recorder to start while the run goes on: it
    fetches from the publishers' caches what was sent while none ran (the world holds its next
    step until it is back), and the two segments read as one whole run."""
    from tests.tools.test_export import read_export
    from tools.export import export_foxglove

    scenario = ["--map", "random:40x40:seed=4", "--robots", "4", "--seed", "3", "--steps", "250", "--deadline", "4"]
    mcap = swarm_runner.tmp / "rec.mcap"
    code, _, err, doc = swarm_runner.launch(*scenario, "--record", str(mcap), "--fault", f"kill:recorder@{step}",
                                            timeout=90)
    assert code == 0, err[-3000:]
    assert "new segment" in err and "waiting for the recorder" in err
    rec = read_recording(mcap)
    assert rec.segments == 2 and rec.truncated  # the first segment was cut by the kill
    assert rec.refetched > 0  # the new recorder fetched again what the first one had written
    a = analyse_file(mcap)  # the pieces read as one run
    assert a.doc["steps"] == 250 and a.doc["coverage"] == doc["coverage"] and a.doc["finished"]
    assert a.doc["gaps"] == 0 and a.doc["duplicates"] == 0 and a.doc["missed_reported"] == 0
    v = verify(read_recording(mcap))
    assert v.ok and v.decisions == 4 * 250 and not v.skipped and v.unverified_tail is None
    out = tmp_path / "fox.mcap"
    export_foxglove(mcap, out)
    steps = [m["step"] for _, m in read_export(out)[1]["/stats"]]
    assert steps == list(range(251))  # every step of the run, across the segments
    assert doc == swarm_runner.sim(*scenario[:-2])  # the recorder is not part of the decisions


@pytest.mark.parametrize("spec", ["drop:vbin:0.3", "delay:vbin:400"])
def test_decision_chain_faults(swarm_runner, clean, spec):
    doc, err, mcap = run_fault(swarm_runner, spec)
    check(doc, clean, spec, mcap)
    assert "went around" in err


@pytest.mark.parametrize("security", ["secured", "insecure"])
def test_garbage_everywhere_changes_nothing(swarm_runner, clean, security):
    """Secured (the default), the rogue's certificate admits it to the bus but grants it no key:
    the router drops all it puts, so not one message of it is recorded. --insecure, it reaches
    every receiver, which must drop it (it lacks the run's nonce)."""
    extra = ("--insecure",) if security == "insecure" else ()
    doc, err, mcap = run_fault(swarm_runner, "garbage:all@1", "--deadline", "4", *extra)
    assert doc == clean == swarm_runner.sim(*SCENARIO)
    a = analyse_file(mcap)
    if security == "secured":
        assert a.doc["message_totals"]["invalid"] == 0 and not a.doc["message_totals"]["unattributed"]
        assert a.doc["provenance"]["mode"] == "certificates" and "rogue" in a.doc["provenance"]["certificates"]
    else:
        assert a.doc["message_totals"]["invalid"] > 100  # the garbage was there, and was refused
        assert a.doc["provenance"]["mode"] == "none"
    assert a.doc["gaps"] == 0 and a.doc["duplicates"] == 0
    # garbage on the done key did not end the recording early: it holds the whole run
    assert a.doc["steps"] == 30 and a.doc["coverage"] == doc["coverage"]
    assert assert_verifies(mcap) == []


def test_bad_fault_specs_are_one_line(swarm_runner):
    for spec in ("kill:robot9@1", "stop:robot1@3", "explode:world@1"):
        code, _, err, _ = swarm_runner.launch(*SCENARIO, "--fault", spec)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "--fault" in err
