"""`oracle`: the known-map bound. It reads the ground truth (through
:meth:`Planner.bind_ground_truth`), so it runs in `swarm sim` and `swarm bench` only
(``distributed = False``: `swarm launch` refuses it with one line).

With the map known it plans once: viewpoints whose 3x3 windows cover every cell a robot can
sense, routed over the robots to minimise the longest route (:mod:`swarm.core.routing`, shared
with binswarm), then trimmed to the step budget when the routes do not fit; each robot follows
its route under the chain's legality rules. An achievable plan, so the true limit of any planner
lies between it and the naive bound. The full account: docs/planners.md#oracle.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core import route_kernels
from swarm.core.cooperation import Token
from swarm.planners.base import Decision, DecisionContext, Planner, route_kernels_cached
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
    keeps_memory = True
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
    def prepare(cls, progress: Callable[[int, int], None] | None = None) -> None:
        route_kernels.warm_up(progress)

    @classmethod
    def prepared(cls) -> bool:
        return route_kernels_cached()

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
