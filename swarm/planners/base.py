"""The one planner interface every algorithm implements, and the turn it takes in the chain.

A planner decides for one robot at a time from that robot's own belief and the token handed
down the decision order. It holds no per-robot state itself: what a robot must remember between
steps lives in ``ctx.memory``, owned by that robot, so the same planner object serves all robots
in the lockstep simulator and exactly one robot in a robot process.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from swarm.core.belief import Belief
from swarm.core.chains import Reach
from swarm.core.cooperation import Cell, Token, legal_moves, record_decision
from swarm.core.geometry import DIRECTIONS
from swarm.core.rng import Purpose, rng_for
from swarm.planners.config import OptionError, PlannerConfig


@dataclass
class DecisionContext:
    robot: int
    step: int
    seed: int
    positions: np.ndarray  # (N, 2) current cells of all robots
    belief: Belief  # this robot's own copy
    heading: int | None  # heading of this robot's last move
    memory: dict[str, Any]  # this robot's persistent planner memory
    budget: int | None = None  # the run's step budget (None: unknown); only budget-aware planners read it

    @property
    def cell(self) -> Cell:
        return (int(self.positions[self.robot][0]), int(self.positions[self.robot][1]))

    def rng(self, purpose: Purpose) -> np.random.Generator:
        return rng_for(self.seed, self.step, self.robot, purpose)


@dataclass(frozen=True)
class Decision:
    heading: int | None  # None: stay (only when no legal move exists)
    path: tuple[Cell, ...] = ()  # the cells it plans to visit, first = next cell

    def next_cell(self, here: Cell) -> Cell:
        if self.heading is None:
            return here
        dr, dc = DIRECTIONS[self.heading]
        return (here[0] + int(dr), here[1] + int(dc))


def route_kernels_cached() -> bool:
    """Whether numba's on-disk cache holds compiled route kernels (``cache=True`` writes its index
    files beside the module, in ``__pycache__``): then binswarm and the oracle only load them."""
    spec = importlib.util.find_spec("swarm.core.route_kernels")  # found, not imported: that would load numba
    if spec is None or spec.origin is None:
        return False
    return any((Path(spec.origin).parent / "__pycache__").glob("route_kernels.*.nbi"))


class Planner(ABC):
    name: ClassVar[str]
    #: False for planners that must not run in the distributed swarm (they read ground truth).
    distributed: ClassVar[bool] = True
    #: The swarm's default per-step deadline (s) for this planner: long enough for its slowest
    #: decisions, so that a fault-free run never goes around a robot that is merely thinking.
    step_deadline_s: ClassVar[float] = 1.0
    #: True for planners whose decisions depend on the run's step budget (``ctx.budget``): the
    #: bench then runs them with the paper's budget for the numbers at the limit.
    reads_budget: ClassVar[bool] = False
    #: True for planners that are handed the ground truth before the run (:meth:`bind_ground_truth`);
    #: they must also set ``distributed = False``.
    reads_ground_truth: ClassVar[bool] = False
    #: True for planners that keep what they decided in ``ctx.memory`` from step to step (a
    #: recording does not hold it: its decisions can be re-run only from the run's start).
    keeps_memory: ClassVar[bool] = False

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self.prepare()  # now, not inside a (timed) decision

    @classmethod
    def prepare(cls, progress: Callable[[int, int], None] | None = None) -> None:
        """One-off work before deciding (binswarm and the oracle: compiling their kernels into the
        on-disk cache), with ``progress(done, total)`` on the way. The supervisor runs it once
        before a swarm starts, so that each robot process, constructing its planner, only loads
        what was compiled."""

    @classmethod
    def prepared(cls) -> bool:
        """Whether :meth:`prepare` finds its work done already (kernels in the on-disk cache)."""
        return True

    @classmethod
    def prepare_telling(cls, write: Callable[[str], None], live: bool = True) -> None:
        """:meth:`prepare`; when it has work to do (the first run of a checkout), tell ``write``,
        with progress updated in place when ``live`` (a terminal), so that half a minute of
        compiling does not look like a hang."""
        if cls.prepared():
            cls.prepare()
            return
        what = f"compiling {cls.name}'s kernels (once per checkout)"
        write(f"{what} ...")
        cls.prepare((lambda done, total: write(f"\r{what}: {done}/{total}")) if live else None)
        write("\n")

    def bind_ground_truth(self, obstacles: np.ndarray, starts: np.ndarray, seed: int, budget: int) -> None:
        """Called once before the first step by the in-process simulator (never by the distributed
        swarm) with the run's true obstacle grid ((H, W) bool), the robots' start cells ((N, 2)),
        the seed and the step budget. A no-op: only planners with ``reads_ground_truth`` use it."""

    def token_reach(self) -> Reach | None:
        """How far one decision writes and reads the token (swarm.core.chains), or None when it
        may read anything in it (goals or plans of robots anywhere): then it has only the
        single chain."""
        return None

    def separation(self) -> int | None:
        """The distance beyond which robots decide at once under ``--chains local`` (None: the
        single chain, the paper's, or what this planner needs; :func:`check_chains`, which
        ``make_planner`` runs, refuses local chains to a planner without them)."""
        if self.config.chains != "local":
            return None
        reach = self.token_reach()
        return None if reach is None else reach.separation

    def begin_step(self, token: Token, ctx: DecisionContext) -> None:
        """Called by the first robot of a step's order, before it decides."""

    @abstractmethod
    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        """Choose a legal heading (``legal[d]``) or None when nothing is legal; may update token."""


#: The reach of a planner that reads nothing in the token but the move rules: it writes its next
#: cell, and the cells next to it are what it reads (:func:`swarm.core.cooperation.legal_moves`).
MOVE_RULES_ONLY = Reach(1, 1)


def check_chains(planner: Planner) -> None:
    """``--chains local`` with a planner that reads the whole token is a user error (one line)."""
    if planner.config.chains == "local" and planner.token_reach() is None:
        raise OptionError(f"--chains local: {planner.name} reads the whole token (goals or plans of robots "
                          "anywhere), so it has only the single chain; local chains work with proposed, bin, "
                          "dmpc and random")


class IllegalDecision(RuntimeError):
    """A planner returned a move the legality rules forbid: a bug in that planner."""


def take_turn(planner: Planner, ctx: DecisionContext, token: Token) -> Decision:
    """One robot's place in the decision chain: legality, the planner's choice, the record."""
    if not token.decided:
        planner.begin_step(token, ctx)
    legal = legal_moves(ctx.belief.obstacle, ctx.positions, ctx.robot, token)
    decision = planner.decide(ctx, token, legal)
    if decision.heading is None:
        if legal.any():
            raise IllegalDecision(f"{planner.name}: robot {ctx.robot} stayed with legal moves available")
    elif not legal[decision.heading]:
        raise IllegalDecision(f"{planner.name}: robot {ctx.robot} chose illegal heading {decision.heading}")
    here = ctx.cell
    nxt = decision.next_cell(here)
    record_decision(token, ctx.robot, nxt, decision.path or ((nxt,) if nxt != here else ()))
    return decision


def choose(values: np.ndarray, legal: np.ndarray, rng_factory) -> int | None:
    """argmax of ``values`` over legal headings, ties by a seeded draw; None if nothing is legal."""
    if not legal.any():
        return None
    v = np.where(legal, values, -np.inf)
    best = np.flatnonzero(v >= v.max() - 1e-12)
    return int(best[0]) if len(best) == 1 else int(rng_factory().choice(best))
