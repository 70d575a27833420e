"""`oracle`: the known-map bound. It reads the ground truth, so it runs in `swarm sim` and
`swarm bench` only (``distributed = False``: `swarm launch` refuses it with one line).

What it is for
--------------
Every other planner explores an unknown map. The oracle is handed the map, the starts and the
step budget before the run and plans the whole search in advance, so every table can show the
gap between a planner and a *plan that is achievable on that very instance*. The true limit of
any planner lies between the oracle and the naive bound: the robots' start windows sense at
most 9 cells each, and a move senses at most 5 new cells (a diagonal move; a straight one 3),
so covering all ``C`` cells with ``N`` robots takes at least ``ceil((C - 9 N) / (5 N))`` steps
(:func:`naive_bound`).

How it gets the ground truth
----------------------------
Through the hook the `Planner` interface declares for it: the oracle sets
``reads_ground_truth = True`` (and ``distributed = False``), and :func:`swarm.sim.bind_ground_truth`
calls ``planner.bind_ground_truth(obstacles, starts, seed, budget)`` once before the first step,
in `swarm sim` and in the bench's own loop. ``decide`` raises if the planner was never bound.

The plan (computed once, in ``bind_ground_truth``)
--------------------------------------------------
1. **Cells to cover**: every cell inside the 3x3 window of a free cell reachable from the starts
   (obstacle cells count: they are searched when sensed from a neighbour).
2. **Viewpoints**: a set of free cells whose windows cover them all. Three candidate sets are
   built and each is carried through steps 3-5; the plan with the best result wins:

   * ``greedy``: greedy set cover (the cell whose window holds the most uncovered cells; ties
     row-major), which tends to tile the map with disjoint windows, 3 cells apart;
   * ``lanes-k`` for both diagonal directions: the cells of diagonal lanes 5 apart
     (``(r - c) mod 5 = k`` or ``(r + c) mod 5 = k``: a robot walking such a lane senses 5 new
     cells per move, the maximum) that lie in unbroken runs of at least 3 free cells, completed
     greedily where obstacles break the lanes; the offset ``k`` is the one whose lanes cross the
     fewest obstacle cells.

   Redundant viewpoints (every cell of the window covered by another one) are then pruned.
3. **Routes**: viewpoints are assigned to robots and ordered to minimise the makespan (the
   longest route, in moves, with breadth-first distances on the 8-connected free grid, corner
   cutting allowed as the robots move; one breadth-first search per viewpoint, compiled). A single
   route through every viewpoint is built first (nearest neighbour, then the local search below)
   and cut into N consecutive arcs, one per robot, minimising the longest start-to-arc plus arc
   length (:func:`split_tour`). Local search then improves the N routes: 2-opt within a route,
   relocation of segments of 1-3 viewpoints (optionally reversed) to any position of any route,
   and exchange of two routes' tails (2-opt*). A move is taken when it does not lengthen the
   longest route and lowers ``sum((L / max L) ** 12)`` over the route lengths (a smooth stand-in
   for comparing the sorted lengths). The search stops after ``search_work`` candidate
   positions (a work cap, not a clock: the plan is the same on any machine and under any load).
   The search is compiled (:mod:`swarm.core.route_kernels`). The default cap (3 million) is
   where more work stops shortening the makespan on 40x40 bench instances.
4. **Responsibilities**: every cell to cover is assigned to the viewpoint that covers it first
   in the plan's time (route distance); a viewpoint whose assigned cells are all searched is
   skipped, which keeps coverage complete (each cell's viewpoint is either visited or its cells
   were already seen) and lets the windows swept on the way shorten the routes.
5. **Rehearsal**: each candidate plan is played out exactly as the simulator will run it (the
   same decision order, the same legality rules, the same move rule below), which gives its
   true makespan and coverage curve; the candidate with the smallest makespan wins (then the
   most cells covered early). The winner's routes are then re-balanced up to ``rebalance``
   times by their rehearsed finishing times rather than their planned lengths (the windows
   swept on the way save some routes more moves than others), kept while the rehearsal improves.
   Candidates are cached per instance (the bench runs the oracle with two budgets on the same
   instance).

Budget-aware variant
--------------------
When the step budget is shorter than the winning plan's makespan, the goal becomes the most
cells covered *by the budget*: each candidate's routes are trimmed to a length limit by dropping
the viewpoints with the least gain (assigned cells) per move of detour, then refilled with the
dropped ones that fit, best gain first (:func:`trim_to_budget`). Limits from the budget to 30 %
above it are tried, since skipped viewpoints make routes shorter than planned. Every variant is
rehearsed up to the budget, and the one covering most cells by then is kept (the untrimmed
plans are candidates too).

Moving (each decision)
----------------------
A robot skips the viewpoints of its route whose assigned cells are all searched and heads for
the next one: among the legal moves that get closest to it (breadth-first distance on the free
grid) it takes the one that senses the most unsearched cells, then the lowest heading. When a
robot is blocked (another robot's cell), the same rule takes the legal move that keeps it
closest, and its route continues from wherever it is: the remainder is re-planned lazily,
step by step. A robot whose route is done helps: it heads for the pending viewpoint of another
robot that it would reach the furthest ahead of that robot (``help``), and failing that for the
nearest cell that still senses something. Once everything is searched it keeps moving (the
lowest legal heading): robots stay only when boxed in.

Everything is a function of the scenario (map, starts, seed, budget) and the shared belief: no
randomness is needed.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core import route_kernels
from swarm.core.cooperation import Token
from swarm.planners.base import Decision, DecisionContext, Planner
from swarm.planners.config import parse_options
from swarm.core.routing import (INF, Fields, Geometry, Plan, Rehearsal, RouteSearch, best_by_budget, rehearse,
                           viewpoint_kinds, viewpoint_sets)

MEMORY_KEY = "oracle_next"  # index of the next viewpoint of the robot's route
TRIM_SLACK = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)  # budget mode: routes trimmed to budget * (1 + slack)


@dataclass(frozen=True)
class OracleParams:
    """Knobs; override with ``PlannerConfig(options={"oracle": {...}})``."""

    viewpoints: str = "greedy,lanes"  # candidate viewpoint sets: greedy and/or lanes
    search_work: int = 3_000_000  # candidate positions the local search may look at per plan (a work cap)
    budget_aware: bool = True  # when the budget is shorter than the makespan, maximise coverage by the budget
    help: bool = True  # a robot whose route is done goes for other robots' pending viewpoints
    rebalance: int = 2  # re-balance the best plan by its rehearsed finishing times, at most this often

    def __post_init__(self) -> None:
        viewpoint_kinds(self.viewpoints, "oracle")  # a ValueError for an unknown kind

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "OracleParams":
        return parse_options(cls, "oracle", options)

    @property
    def viewpoint_sets(self) -> tuple[str, ...]:
        return viewpoint_kinds(self.viewpoints, "oracle")


def naive_bound(cells: int, robots: int) -> int:
    """Steps any planner needs at least to sense ``cells`` cells with ``robots`` robots: the start
    windows sense at most 9 cells each, every move at most 5 new ones."""
    return max(0, -(-(cells - 9 * robots) // (5 * robots)))


# --------------------------------------------------------------------------- the planner


_CACHE: OrderedDict[tuple, "Candidates"] = OrderedDict()
_CACHE_SIZE = 4


@dataclass
class Candidate:
    name: str  # the viewpoint set
    plan: Plan
    rehearsal: Rehearsal
    nodes: np.ndarray  # flat index of each route-search node (the starts first)
    matrix: np.ndarray  # distances between the nodes


@dataclass
class Candidates:
    items: list[Candidate]
    work: int  # local-search evaluations spent


def _key(c: Candidate) -> tuple:
    return (c.rehearsal.makespan if c.rehearsal.makespan is not None else INF, -sum(c.rehearsal.curve))


def plan_candidates(obstacles: np.ndarray, starts: np.ndarray, seed: int, params: OracleParams) -> Candidates:
    """Every candidate min-makespan plan of a scenario, rehearsed to full coverage (cached: the
    bench runs the same instance with two budgets)."""
    obstacles = np.asarray(obstacles, bool)
    key = (obstacles.tobytes(), obstacles.shape, np.asarray(starts, np.int64).tobytes(), int(seed), params)
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    geo = Geometry(obstacles, starts)
    n = len(geo.starts)
    sets = viewpoint_sets(geo, params.viewpoint_sets)
    on_start = set(geo.starts.tolist())
    fields = Fields.of(geo, {v for _, vs in sets for v in vs})
    limit = 4 * naive_bound(int(geo.need.sum()), n) + 4 * (geo.height + geo.width)
    items, work = [], 0
    for name, vs in sets:
        # a viewpoint on a start cell is sensed at step 0: it needs no visit
        nodes = np.concatenate([geo.starts, np.array([v for v in vs if v not in on_start], dtype=np.int64)])
        matrix = fields.matrix(nodes)
        search = RouteSearch(matrix, n, params.search_work)
        routes = search.solve()
        work += search.evals
        plan = Plan(geo, [[int(nodes[v]) for v in r] for r in routes], fields, params.help)
        items.append(Candidate(name, plan, rehearse(plan, seed, limit), nodes, matrix))
    best = min(items, key=_key)
    for _ in range(params.rebalance):
        # balance the routes' rehearsed finishing times rather than their planned lengths: the
        # windows swept on the way save some routes more moves than others
        node_of = {int(v): k for k, v in enumerate(best.nodes.tolist())}
        routes = [[node_of[v] for v in r] for r in best.plan.routes]
        search = RouteSearch(best.matrix, n, params.search_work // 4)
        finish = best.rehearsal.finish
        search.offsets = np.array([f - search.length(i, r) for i, (f, r) in enumerate(zip(finish, routes))], dtype=float)
        routes = search.solve(routes)
        work += search.evals
        plan = best.plan.with_routes([[int(best.nodes[v]) for v in r] for r in routes])
        cand = Candidate(best.name.split("/")[0] + "/rebalanced", plan, rehearse(plan, seed, limit),
                         best.nodes, best.matrix)
        if _key(cand) >= _key(best):
            break
        items.append(cand)
        best = cand
    out = Candidates(items, work)
    _CACHE[key] = out
    if len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out


def build_plan(obstacles: np.ndarray, starts: np.ndarray, seed: int, budget: int,
               params: OracleParams) -> tuple[Plan, Rehearsal, dict]:
    """The oracle's plan for one scenario: (plan, its rehearsal, a summary for the record)."""
    cands = plan_candidates(obstacles, starts, seed, params)
    best = min(cands.items, key=_key)
    plan, rh = best.plan, best.rehearsal
    info = {"viewpoint_set": best.name, "viewpoints": sum(len(r) for r in plan.routes), "makespan": rh.makespan,
            "candidates": {c.name: c.rehearsal.makespan for c in cands.items}, "work": cands.work,
            "budget": budget, "budget_mode": False}
    if params.budget_aware and (rh.makespan is None or rh.makespan > budget):
        # the most cells by the budget: each candidate as it is and trimmed to it
        plan, rh = best_by_budget([(c.plan, c.rehearsal) for c in cands.items], budget, TRIM_SLACK,
                                  lambda p: rehearse(p, seed, budget))
        info.update(budget_mode=True, covered_by_budget=rh.covered_by(budget))
    return plan, rh, info


class OraclePlanner(Planner):
    name = "oracle"
    distributed = False  # it reads the ground truth
    reads_ground_truth = True
    reads_budget = True  # its plan depends on the step budget (the bench runs it with the paper's)

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.params = OracleParams.from_options(self.config.options)
        self.plan: Plan | None = None
        self.rehearsal: Rehearsal | None = None
        self.info: dict = {}

    @classmethod
    def prepare(cls) -> None:
        route_kernels.warm_up()

    def bind_ground_truth(self, obstacles: np.ndarray, starts: np.ndarray, seed: int, budget: int) -> None:
        """Called once by the simulator before the run: plan the whole search on the true map."""
        self.plan, self.rehearsal, self.info = build_plan(obstacles, starts, seed, budget, self.params)

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        if self.plan is None:
            raise RuntimeError("oracle: bind_ground_truth was not called before the first decision")
        plan = self.plan
        geo = plan.geo
        searched = geo.pad(ctx.belief.searched)
        positions = [geo.flat((int(r), int(c))) for r, c in ctx.positions]
        heading, nxt = plan.step(ctx.robot, ctx.memory.get(MEMORY_KEY, 0), positions[ctx.robot], searched, legal,
                                 positions)
        ctx.memory[MEMORY_KEY] = nxt
        return Decision(heading)
