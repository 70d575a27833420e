"""The in-process lockstep simulator: the core and the world model, with no transport.

The loop is the one the distributed swarm runs, step for step: sense -> share -> BIN update ->
ordered decisions with the token -> arbitrated move. Every robot has its own belief here too, so
the simulator is the reference that every `swarm launch` run is compared against.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from swarm.core.belief import Belief, Observation
from swarm.core.cooperation import Token, decision_order
from swarm.core.geometry import heading_of, window_slices
from swarm.planners import DecisionContext, Planner, PlannerConfig, make_planner, take_turn
from swarm.core.result import RunResult
from world.scenario import Scenario
from world.model import World

log = logging.getLogger(__name__)


@dataclass
class RobotState:
    """What one robot carries between steps (its own belief, heading and planner memory)."""

    robot: int
    belief: Belief
    heading: int | None = None
    memory: dict = field(default_factory=dict)
    planned: tuple[tuple[int, int], ...] = ()


@dataclass
class StepRecord:
    step: int
    order: list[int]
    planned: dict[int, tuple[tuple[int, int], ...]]


@dataclass
class SimOutput:
    result: RunResult
    beliefs: list[Belief]
    bin_snapshots: dict[int, np.ndarray]
    records: list[StepRecord]


def share(robots: Iterable[RobotState], observations: list[Observation]) -> None:
    """Every robot's copy receives every robot's observations, then updates its BIN.

    Robots may share one Belief object (the simulator's fast path: under full sharing all
    copies are identical); each distinct copy is updated once.
    """
    for belief in {id(s.belief): s.belief for s in robots}.values():
        for obs in observations:
            belief.apply(obs)
        belief.update_bin()


def decide_step(planner: Planner, robots: list[RobotState], positions: np.ndarray, step: int,
                seed: int, alive: np.ndarray | None = None,
                budget: int | None = None) -> tuple[Token, dict[int, tuple[int, int]]]:
    """Algorithm 4 for one step: the order, then each robot's turn with the token."""
    order = decision_order(positions, seed, step, alive)
    token = Token(step, order)
    for rid in order:
        state = robots[rid]
        ctx = DecisionContext(rid, step, seed, positions, state.belief, state.heading, state.memory, budget)
        decision = take_turn(planner, ctx, token)
        state.planned = decision.path
    return token, dict(token.decided)


def bind_ground_truth(planner: Planner, scenario: Scenario) -> None:
    """Hand the ground truth to a planner that asks for it, once, before the first step.

    A planner that may read the true map (the known-map ``oracle``, ``distributed = False``)
    defines ``bind_ground_truth(scenario)``; every other planner sees only its belief. The
    distributed swarm never calls this (`swarm launch` refuses non-distributed planners).
    """
    bind = getattr(planner, "bind_ground_truth", None)
    if bind is not None:
        bind(scenario)


def simulate(scenario: Scenario, algorithm: str = "proposed", config: PlannerConfig | None = None,
             snapshot_steps: Iterable[int] = (), on_step: Callable[[int, float], None] | None = None,
             planner: Planner | None = None, separate_beliefs: bool = False) -> SimOutput:
    config = config or PlannerConfig()
    planner = planner or make_planner(algorithm, config)
    bind_ground_truth(planner, scenario)
    grid = scenario.grid
    world = World(grid.obstacles, scenario.targets, scenario.starts)
    n = len(scenario.starts)
    if separate_beliefs:
        robots = [RobotState(i, Belief.empty(grid.obstacles.shape, config.bin)) for i in range(n)]
    else:
        shared = Belief.empty(grid.obstacles.shape, config.bin)
        robots = [RobotState(i, shared) for i in range(n)]
    paths = [[(int(r), int(c))] for r, c in scenario.starts]
    wanted = set(snapshot_steps)
    snapshots: dict[int, np.ndarray] = {}
    records: list[StepRecord] = []
    share(robots, world.sense_all(0))
    coverage = [world.coverage()]
    if 0 in wanted:
        snapshots[0] = robots[0].belief.Q.copy()
    for step in range(scenario.steps):
        positions = world.positions.copy()
        token, proposed = decide_step(planner, robots, positions, step, scenario.seed, budget=scenario.steps)
        records.append(StepRecord(step, token.order, {i: robots[i].planned for i in token.order}))
        arb = world.arbitrate(proposed)
        for rid, reason in arb.refused:
            log.warning("step %d: move of robot %d refused (%s)", step, rid, reason)
        for i in range(n):
            move = arb.positions[i] - positions[i]
            d = heading_of(move)
            if d is not None:
                robots[i].heading = d
            paths[i].append((int(arb.positions[i][0]), int(arb.positions[i][1])))
        share(robots, world.sense_all(step + 1))
        coverage.append(world.coverage())
        if step + 1 in wanted:
            snapshots[step + 1] = robots[0].belief.Q.copy()
        if on_step:
            on_step(step + 1, coverage[-1])
    result = RunResult(grid.source, grid.height, grid.width, planner.name, scenario.seed, scenario.steps,
                       paths, [(int(r), int(c)) for r, c in scenario.targets], int(world.found.sum()), coverage)
    return SimOutput(result, [r.belief for r in robots], snapshots, records)


def bin_snapshots_from_paths(obstacles: np.ndarray, paths: list[np.ndarray], config: PlannerConfig,
                             snapshot_steps: Iterable[int]) -> dict[int, np.ndarray]:
    """Rebuild the shared BIN at chosen steps from the paths alone.

    A robot's belief depends only on what was sensed, and sensing depends only on where the
    robots stood, so the BIN of any run (a swarm run, a recording) can be recomputed exactly.
    """
    wanted = set(snapshot_steps)
    belief = Belief.empty(obstacles.shape, config.bin)
    out: dict[int, np.ndarray] = {}
    steps = max((len(p) for p in paths), default=1) - 1
    for k in range(steps + 1):
        for i, p in enumerate(paths):
            if k < len(p):
                cell = (int(p[k][0]), int(p[k][1]))
                rs, cs = window_slices(obstacles.shape, cell)
                belief.apply(Observation(i, k, cell, obstacles[rs, cs]))
        belief.update_bin()
        if k in wanted:
            out[k] = belief.Q.copy()
    return out
