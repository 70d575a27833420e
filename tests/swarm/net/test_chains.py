"""Local decision chains in the real swarm: the concurrent waves give `swarm sim`'s paths, and the
faults that go around a robot still end in a legal run."""

import pytest

from tests.faults.test_faults import assert_legal
from world.maps import load_map

#: 12 robots on 40x40: far enough apart that several decide at once, near enough to wait for each other
SPREAD = ["--map", "random:40x40:seed=1", "--robots", "12", "--seed", "2", "--steps", "30", "--chains", "local"]


@pytest.mark.parametrize("algorithm", ["proposed", "bin"])
def test_local_chains_in_launch_reproduce_sim(swarm_runner, algorithm):
    args = [*SPREAD, "--algorithm", algorithm]
    code, _, err, doc = swarm_runner.launch(*args, "--deadline", "5", "--no-record")
    assert code == 0, err[-2000:]
    ref = swarm_runner.sim(*args)
    assert doc == ref
    single = swarm_runner.sim(*[a for a in args if a not in ("--chains", "local")])
    assert doc["robots"] != single["robots"]  # the waves are a different order from the paper's chain


@pytest.mark.parametrize("spec,sign", [("kill:robot1@8", "robot1 died"), ("drop:vbin:0.3", "went around")])
def test_faults_under_local_chains_end_in_a_legal_run(swarm_runner, spec, sign):
    """(A robot killed between two steps is counted out by the world before anyone waits for it,
    so only a lost part is sure to be gone around.)"""
    code, _, err, doc = swarm_runner.launch(*SPREAD, "--fault", spec, "--no-record", timeout=90)
    assert code == 0, err[-3000:]
    assert_legal(doc, load_map("random:40x40:seed=1").obstacles)
    assert doc["steps"] == 30 and len(doc["coverage"]) == 31
    assert sign in err


def test_local_chains_refuse_a_planner_that_reads_the_whole_token(swarm_runner):
    code, _, err, _ = swarm_runner.launch("--chains", "local", "--algorithm", "frontier")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--chains local" in err
