"""`proposed` and its VBIN options (ProposedParams): the literal whole-grid VBIN and the local one."""

from __future__ import annotations

import pytest

from swarm.core.bin import BinParams
from swarm.core.dmpc import DmpcParams
from swarm.planners import PlannerConfig, make_planner
from swarm.planners.config import OptionError
from swarm.planners.proposed import ProposedParams
from swarm.sim import simulate
from world.scenario import build_scenario

LOCAL = ["--set", "proposed.vbin=local"]
# a scenario on which the local VBIN changes a decision (at step 32), so the launch test below
# compares paths that the option did change
DIFFERING = ["--map", "random:30x30:seed=5", "--robots", "3", "--seed", "3", "--steps", "40",
             "--algorithm", "proposed"]


def _paths(spec: str, robots: int, steps: int, options: dict) -> list:
    scenario = build_scenario(spec, robots=robots, steps=steps, seed=3)
    return simulate(scenario, "proposed", PlannerConfig(options=options)).result.paths


def test_the_literal_vbin_is_the_default_and_the_local_radius_is_derived():
    assert ProposedParams().vbin == "literal" and ProposedParams().radius(DmpcParams(), BinParams()) is None
    local = ProposedParams(vbin="local")
    assert local.radius(DmpcParams(), BinParams()) == 3 + 1 + 4  # L + window + one cell per sub-step
    assert local.radius(DmpcParams(horizon=5), BinParams(substeps=2)) == 5 + 1 + 2
    assert local.radius(DmpcParams(), BinParams(time=0.0)) == 3 + 1  # no integration: the sweep alone
    assert ProposedParams(vbin="local", vbin_radius=11).radius(DmpcParams(), BinParams()) == 11


@pytest.mark.parametrize("options", [{"vbin": "global"}, {"vbin_radius": -1}, {"vbin": 1}, {"radius": 3}])
def test_bad_vbin_options_are_one_line_errors(options):
    with pytest.raises(OptionError, match="proposed"):
        make_planner("proposed", PlannerConfig(options={"proposed": options}))


def test_a_patch_covering_the_map_is_the_literal_vbin():
    literal = _paths("random:20x20:seed=4", 4, 30, {})
    assert _paths("random:20x20:seed=4", 4, 30, {"proposed": {"vbin": "local", "vbin_radius": 40}}) == literal


def test_one_robot_never_reads_a_vbin_so_local_changes_nothing():
    assert _paths("random:30x30:seed=5", 1, 40, {"proposed": {"vbin": "local"}}) == _paths("random:30x30:seed=5", 1,
                                                                                        40, {})


def test_the_local_vbin_changes_decisions_somewhere():
    spec, robots, steps = "random:30x30:seed=5", 3, 40
    assert _paths(spec, robots, steps, {"proposed": {"vbin": "local"}}) != _paths(spec, robots, steps, {})


def test_launch_with_the_local_vbin_reproduces_sim(swarm_runner):
    """The option travels to the robots in the run's configuration: the swarm plans on the local
    VBIN exactly as `swarm sim` does."""
    code, _, err, doc = swarm_runner.launch(*DIFFERING, *LOCAL, "--deadline", "5")
    assert code == 0, err[-2000:]
    ref = swarm_runner.sim(*DIFFERING, *LOCAL)
    assert doc == ref
    assert doc["robots"] != swarm_runner.sim(*DIFFERING)["robots"]  # the option did change the paths
