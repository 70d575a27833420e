"""The in-process lockstep simulator: the core and the world model, with no transport.

The loop is the one the distributed swarm runs, step for step: sense -> share -> BIN update ->
ordered decisions with the token -> arbitrated move. Every robot has its own belief here too, so
the simulator is the reference that every `swarm launch` run is compared against. An
:class:`Observer` may watch the loop (the timing bench times it that way: the loop keeps no clocks).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np

from swarm.core.belief import Belief, Observation
from swarm.core.chains import Schedule, schedule
from swarm.core.cooperation import Token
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
    hops: int = 0  # the critical path of the step's decisions, in robots (the single chain: all)


@dataclass
class SimOutput:
    result: RunResult
    beliefs: list[Belief]
    bin_snapshots: dict[int, np.ndarray]
    records: list[StepRecord]


#: The parts of a run an :class:`Observer` is told about, each with a start and an end.
SETUP = "setup"  # handing the ground truth to the planner, before the first step
DECISIONS = "decisions"  # one step's decision chain: the order, then every robot's turn
TURN = "turn"  # one robot's turn: legality and its planner's decision (the first also begin_step)
UPDATE = "update"  # sharing one step's observations and the BIN update


class Observer:
    """Watches :func:`simulate`'s loop; every hook does nothing here, a subclass overrides some.

    ``start``/``end`` bracket each part of the run (SETUP, DECISIONS, TURN, UPDATE) with its step
    (for UPDATE: the step whose observations are shared, 0 for the first sensing; ``robot`` only
    for TURN); :meth:`stop` may end a run early. Hooks must not change the run.
    """

    def start(self, part: str, step: int, robot: int | None = None) -> None:
        """``part`` of ``step`` begins."""

    def end(self, part: str, step: int, robot: int | None = None) -> None:
        """``part`` of ``step`` is over."""

    def stop(self, steps: int, coverage: float) -> bool:
        """Asked before each step with the steps done and the coverage so far: True ends the run
        there (the result's paths and coverage end at that step)."""
        return False


NO_OBSERVER = Observer()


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
                seed: int, alive: np.ndarray | None = None, budget: int | None = None,
                observer: Observer = NO_OBSERVER) -> tuple[Token, dict[int, tuple[int, int]], Schedule]:
    """Algorithm 4 for one step: the order, then each robot's turn with the token.

    With local chains (the planner's :meth:`~swarm.planners.Planner.separation`) the order is the
    schedule's: the single chain that the concurrent waves of `swarm launch` are equivalent to
    (swarm.core.chains), so one token down it gives their paths.
    """
    sched = schedule(positions, seed, step, alive, planner.separation())
    order = sched.order
    token = Token(step, order)
    for rid in order:
        state = robots[rid]
        ctx = DecisionContext(rid, step, seed, positions, state.belief, state.heading, state.memory, budget)
        observer.start(TURN, step, rid)
        decision = take_turn(planner, ctx, token)
        observer.end(TURN, step, rid)
        state.planned = decision.path
    return token, dict(token.decided), sched


def bind_ground_truth(planner: Planner, scenario: Scenario) -> None:
    """Hand the ground truth to a planner that asks for it, once, before the first step.

    A planner that reads the true map (``reads_ground_truth``, e.g. the known-map ``oracle``;
    ``distributed = False``) gets the obstacle grid, the starts, the seed and the step budget
    through :meth:`Planner.bind_ground_truth`; for every other planner that is a no-op and it sees
    only its belief. The distributed swarm never calls this (`swarm launch` refuses
    non-distributed planners).
    """
    planner.bind_ground_truth(np.asarray(scenario.grid.obstacles, bool), np.asarray(scenario.starts, np.int64),
                              int(scenario.seed), int(scenario.steps))


def simulate(scenario: Scenario, algorithm: str = "proposed", config: PlannerConfig | None = None,
             snapshot_steps: Iterable[int] = (), on_step: Callable[[int, float], None] | None = None,
             planner: Planner | None = None, separate_beliefs: bool = False,
             observer: Observer = NO_OBSERVER) -> SimOutput:
    """Run ``scenario`` in lockstep; ``planner`` overrides the one ``algorithm`` names, and
    ``observer`` watches the loop (see :class:`Observer`)."""
    config = config or PlannerConfig()
    planner = planner or make_planner(algorithm, config)
    observer.start(SETUP, 0)
    bind_ground_truth(planner, scenario)
    observer.end(SETUP, 0)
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
    observations = world.sense_all(0)
    observer.start(UPDATE, 0)
    share(robots, observations)
    observer.end(UPDATE, 0)
    coverage = [world.coverage()]
    if 0 in wanted:
        snapshots[0] = robots[0].belief.Q.copy()
    for step in range(scenario.steps):
        if observer.stop(step, coverage[-1]):
            break
        positions = world.positions.copy()
        observer.start(DECISIONS, step)
        token, proposed, sched = decide_step(planner, robots, positions, step, scenario.seed, budget=scenario.steps,
                                             observer=observer)
        observer.end(DECISIONS, step)
        records.append(StepRecord(step, token.order, {i: robots[i].planned for i in token.order}, sched.hops))
        arb = world.arbitrate(proposed)
        for rid, reason in arb.refused:
            log.warning("step %d: move of robot %d refused (%s)", step, rid, reason)
        for i in range(n):
            move = arb.positions[i] - positions[i]
            d = heading_of(move)
            if d is not None:
                robots[i].heading = d
            paths[i].append((int(arb.positions[i][0]), int(arb.positions[i][1])))
        observations = world.sense_all(step + 1)
        observer.start(UPDATE, step + 1)
        share(robots, observations)
        observer.end(UPDATE, step + 1)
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
