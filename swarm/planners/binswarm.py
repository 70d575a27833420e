"""`binswarm`: the project's own online planner -- routes over viewpoints, re-planned on what the
swarm has sensed, passed down the paper's ordered decision chain.

On the shared belief (unknown cells free, known obstacles blocked) it picks viewpoints whose 3x3
windows cover every unsearched cell a robot could sense and routes them over the robots to
minimise the longest route (:mod:`swarm.core.routing`, shared with the oracle). The first robot of
a step's order re-plans on a receding horizon -- a repair of the current routes against a plan
from scratch, each rehearsed with the chain's real order and legality rules, the sooner kept --
and hands the plan down in the token (``token.extra["binswarm_plan"]``); later robots keep it in
their own ``ctx.memory`` until the next re-plan. When the routes no longer fit the run's step
budget, the variants are trimmed to it and the one covering most by then wins. Past
``max_cells`` map cells it decides as the ``frontier`` planner does
(:func:`swarm.core.frontier_search.coordinated_move`). Everything is deterministic, so `swarm
launch` reproduces `swarm sim`. The full account, and why each choice was made, is
docs/binswarm.md; the measured figures are in the README.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core import route_kernels
from swarm.core.cooperation import Token
from swarm.core.frontier_search import BeliefGrid, FrontierParams, Goal, coordinated_move, first_move, route
from swarm.core.grid import Search, wavefront
from swarm.core.rng import Purpose
from swarm.core.route_plan import PLAN_KEY, RoutePlan
from swarm.core.routing import (Fields, Geometry, Plan, Rehearsal, RouteSearch, best_by_budget, greedy_complete,
                                rehearse, viewpoint_kinds, viewpoint_sets)
from swarm.planners.base import Decision, DecisionContext, Planner, route_kernels_cached
from swarm.planners.config import parse_options

MEMORY_KEY = "binswarm"  # ctx.memory: the plan this robot follows and its place on its route
TRIM_SLACK = (0.0, 0.1, 0.2, 0.3)  # budget mode: routes trimmed to the remaining budget * (1 + slack)
REHEARSAL_CAP = 4  # rehearsals run for at most this many times the map's rows + columns steps
MAX_PATH = 12  # a Decision carries the whole way to its target when it is at most this far


@dataclass(frozen=True)
class BinswarmParams:
    """Knobs; override with ``PlannerConfig(options={"binswarm": {...}})``."""

    replan_every: int = 0  # re-plan every this many steps; 0: by map size (see replan_cells)
    replan_cells: int = 800  # replan_every 0: every ceil((cells / replan_cells) ** 1.5) steps (40x20: 1, 40x40: 3)
    budget_replan_every: int = 1  # ... and this often while the budget is too short for the routes,
    budget_cells: int = 900  # on maps of at most this many cells (larger ones: as usual)
    fresh_every: int = 1  # a plan from scratch competes on re-planning steps that are multiples of this (0: never)
    search_work: int = 100_000  # local-search work cap per plan (candidate positions looked at)
    viewpoints: str = "greedy"  # viewpoint sets of a fresh plan
    wide_viewpoints: str = "greedy,lanes"  # ... in budget mode and in the end game
    endgame_viewpoints: int = 30  # the end game: the plan has at most this many viewpoints left
    budget_aware: bool = True  # trim the routes when the remaining budget is too short
    help: bool = True  # a robot with its route done helps the others
    max_cells: int = 2500  # larger maps: coordinated-frontier decisions instead of routing

    def __post_init__(self) -> None:
        if min(self.replan_every, self.fresh_every, self.search_work, self.endgame_viewpoints) < 0 \
                or min(self.budget_replan_every, self.replan_cells) < 1:
            raise ValueError("binswarm: replan_every, fresh_every, search_work and endgame_viewpoints must be "
                             ">= 0, budget_replan_every and replan_cells >= 1")
        for kinds in (self.viewpoints, self.wide_viewpoints):
            viewpoint_kinds(kinds, "binswarm")  # a ValueError for an unknown kind

    def replan_interval(self, cells: int) -> int:
        """Steps between re-plans on a map of ``cells`` cells: a re-plan's work grows faster than
        the map (more viewpoints, each with a distance field over more cells), so small maps
        afford one every step (which pays: the plan follows what was just sensed) and larger ones
        space them out to keep the mean decision time flat."""
        return self.replan_every or max(1, math.ceil((cells / self.replan_cells) ** 1.5))

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "BinswarmParams":
        return parse_options(cls, "binswarm", options)

    @property
    def viewpoint_sets(self) -> tuple[str, ...]:
        return viewpoint_kinds(self.viewpoints, "binswarm")

    @property
    def wide_viewpoint_sets(self) -> tuple[str, ...]:
        return viewpoint_kinds(self.wide_viewpoints, "binswarm")


# --------------------------------------------------------------------------- planning (pure)


def _geometry(ctx: DecisionContext, present: list[int]) -> Geometry:
    """The belief as a routing map for the ``present`` robots: known obstacles blocked, unknown cells
    free, searched cells done."""
    return Geometry(ctx.belief.obstacle, np.asarray(ctx.positions)[present], ctx.belief.searched)


def _solve(geo: Geometry, fields_: Fields, routes: list[list[int]] | None, extra: list[int],
           params: BinswarmParams) -> Plan:
    """Routes over the viewpoints of ``routes`` plus ``extra`` with local search; ``routes`` None:
    built from scratch (one tour cut into arcs), else warm-started from them, each extra viewpoint
    inserted where it makes its route the shortest."""
    n = len(geo.starts)
    on_start = set(geo.starts.tolist())
    base = [[v for v in r if v not in on_start] for r in routes] if routes is not None else [[] for _ in range(n)]
    nodes = np.concatenate([geo.starts, np.array(sorted({v for r in base for v in r} | set(extra) - on_start),
                                                 dtype=np.int64)])  # route-search node k = nodes[k]
    M = fields_.matrix(nodes)
    node_of = {int(v): k for k, v in enumerate(nodes.tolist())}
    search = RouteSearch(M, n, params.search_work)
    if routes is None:
        solved = search.solve()
    else:
        seqs = [[node_of[v] for v in r] for r in base]
        lengths = [search.length(i, s) for i, s in enumerate(seqs)]
        placed = {k for s in seqs for k in s}
        for v in extra:
            k = node_of[v] if v in node_of else None
            if k is None or k < n or k in placed:
                continue
            best = None
            for i, s in enumerate(seqs):
                full = np.array([i] + s, dtype=np.int64)
                add = M[full, k].copy()  # after position p of the route (its start is p = 0)
                add[:-1] += M[k, full[1:]] - M[full[:-1], full[1:]]
                p = int(np.argmin(add))
                key = (lengths[i] + int(add[p]), int(add[p]), i, p)
                best = key if best is None or key < best else best
            _, add, i, p = best
            seqs[i].insert(p, k)
            lengths[i] += add
            placed.add(k)
        solved = search.solve(seqs)
    return Plan(geo, [[int(nodes[k]) for k in r] for r in solved], fields_, params.help)


def repair_viewpoints(geo: Geometry, routes: list[list[int]]) -> tuple[list[list[int]], list[int]]:
    """(the routes' viewpoints that still sense something to cover and are reachable, the new
    viewpoints (greedy cover) for the cells none of those covers)."""
    kept = [[v for v in r if geo.passable[v] and geo.need[v + geo.window].any()] for r in routes]
    held = [v for r in kept for v in r]
    return kept, greedy_complete(geo, held)[len(held):]


def candidates(geo: Geometry, previous: list[list[int]] | None, with_fresh: bool,
               params: BinswarmParams, kinds: tuple[str, ...]) -> list[Plan]:
    """The repaired plan (if there is a previous one) and, with ``with_fresh`` or without a
    previous plan, one plan from scratch per viewpoint set of ``kinds``, over one set of distance
    fields."""
    repaired = None if previous is None else repair_viewpoints(geo, previous)
    sets = [vs for _, vs in viewpoint_sets(geo, kinds)] if with_fresh or previous is None else []
    wanted: set[int] = {v for vs in sets for v in vs}
    if repaired is not None:
        wanted |= {v for r in repaired[0] for v in r} | set(repaired[1])
    fields_ = Fields.of(geo, wanted)
    out = [] if repaired is None else [_solve(geo, fields_, repaired[0], repaired[1], params)]
    return out + [_solve(geo, fields_, None, vs, params) for vs in sets]


def _rehearsal(plan: Plan, ctx: DecisionContext, searched: np.ndarray, limit: int) -> Rehearsal:
    return rehearse(plan, ctx.seed, limit, ctx.step, searched, [int(s) for s in plan.geo.starts])


def _finish(r: Rehearsal) -> tuple[int, int]:
    """Sooner is better; then more cells covered early."""
    return (r.makespan if r.makespan is not None else 10 ** 9, -sum(r.curve))


def make_plan(ctx: DecisionContext, previous: RoutePlan | None, params: BinswarmParams,
              present: list[int] | None = None) -> RoutePlan:
    """The plan for the swarm from this robot's belief: repaired from ``previous`` (fresh when
    there is none, or competing with a fresh one on steps that are multiples of ``fresh_every``),
    trimmed to the remaining budget when it would not finish in it. In budget mode and in the end
    game (at most ``endgame_viewpoints`` left) fresh plans also come from ``wide_viewpoints``:
    lanes sense the most per move, which pays when moves are short, and small plans make the
    extra candidates cheap where the makespan is decided.
    Only the ``present`` robots (those in the step's order; None: all) get viewpoints: a dead or
    stalled robot's share goes to the others."""
    n = len(ctx.positions)
    present = list(range(n)) if present is None else sorted(present)
    geo = _geometry(ctx, present)
    searched = geo.pad(ctx.belief.searched)
    cap = REHEARSAL_CAP * (geo.height + geo.width)
    previous_routes = None if previous is None else [list(previous.routes[i]) for i in present]
    left = None if ctx.budget is None else ctx.budget - ctx.step
    fresh_due = bool(params.fresh_every) and ctx.step % params.fresh_every == 0
    expect_tight = params.budget_aware and previous is not None and previous.tight
    end_game = previous is not None and sum(len(r) for r in previous.routes) <= params.endgame_viewpoints
    kinds = params.wide_viewpoint_sets if expect_tight or end_game else params.viewpoint_sets
    plans = candidates(geo, previous_routes, fresh_due or expect_tight, params, kinds)
    tight = params.budget_aware and left is not None and left > 0 and _longest(plans[0]) > left
    if tight and (not (fresh_due or expect_tight) or kinds != params.wide_viewpoint_sets):
        # a short budget: every re-plan weighs fresh plans too, from the wide viewpoint sets
        plans = candidates(geo, previous_routes, True, params, params.wide_viewpoint_sets)
    elif not tight and expect_tight and not fresh_due:
        plans = plans[:1]  # the budget fits again: the repaired plan, as on any other step
    if len(plans) == 1 and not tight:
        return _route_plan(plans[0], ctx.step, False, present, n)  # nothing to choose: no rehearsal needed
    if len(plans) > 2 and not tight:  # the repaired plan against the fresh one with the shortest longest route
        plans = [plans[0], min(plans[1:], key=_longest)] if previous is not None else plans
    rehearsed = [(p, _rehearsal(p, ctx, searched, cap)) for p in plans]
    plan, rh = min(rehearsed, key=lambda pr: _finish(pr[1]))  # the first (repaired) wins ties
    if tight and (rh.makespan is None or rh.makespan > left):
        # the most cells by the budget: every candidate as it is and trimmed to it
        plan, _ = best_by_budget(rehearsed, left, TRIM_SLACK, lambda p: _rehearsal(p, ctx, searched, left))
    return _route_plan(plan, ctx.step, tight, present, n)


def _longest(plan: Plan) -> int:
    """The longest planned route, in moves."""
    return max((e[-1] for e in plan.arrivals if e), default=0)


def _route_plan(plan: Plan, step: int, tight: bool, present: list[int], robots: int) -> RoutePlan:
    """The plan over all ``robots``: the routes of the ``present`` ones, nothing for the others;
    each viewpoint with its planned arrival step."""
    routes: list[tuple[int, ...]] = [()] * robots
    etas: list[tuple[int, ...]] = [()] * robots
    for k, r, e in zip(present, plan.routes, plan.arrivals):
        routes[k], etas[k] = tuple(r), tuple(step + t for t in e)
    return RoutePlan(step, tuple(routes), tuple(etas), tight)


# --------------------------------------------------------------------------- moving (pure)


class LazySearch:
    """The robot's breadth-first search, grown only as far as the questions asked of it need: the
    next viewpoint is usually a few moves away, so most decisions touch a few dozen cells."""

    def __init__(self, grid: BeliefGrid, here: int) -> None:
        self.search = Search.empty(grid.size)
        self._layers = wavefront(grid, here, self.search)
        self.done = False

    def distance(self, cell: int) -> int:
        """Moves to ``cell`` (-1: unreachable)."""
        while self.search.dist[cell] < 0 and not self.done:
            self.complete_layer()
        return int(self.search.dist[cell])

    def complete_layer(self) -> None:
        try:
            next(self._layers)
        except StopIteration:
            self.done = True

    def everything(self) -> Search:
        while not self.done:
            self.complete_layer()
        return self.search


def target_of(plan: RoutePlan, robot: int, nxt: int, grid: BeliefGrid, reach: LazySearch, now: int,
              help_others: bool) -> tuple[int | None, int]:
    """(the cell to head for, the route position to keep): the next viewpoint of its route that
    still senses something and is reachable; when the route is done, another robot's such
    viewpoint it would reach furthest ahead of that robot's planned arrival (ties: nearer, then
    the lower index); failing that, the nearest reachable cell that senses something."""
    route_ = plan.routes[robot]
    while nxt < len(route_) and not (grid.sensed[route_[nxt]] > 0 and reach.distance(route_[nxt]) > 0):
        nxt += 1
    if nxt < len(route_):
        return route_[nxt], nxt
    search = reach.everything()
    if help_others:
        best = None
        for j, (r, eta) in enumerate(zip(plan.routes, plan.eta)):
            if j == robot:
                continue
            for v, t in zip(r, eta):
                d = int(search.dist[v])
                if d > 0 and grid.sensed[v] > 0:
                    key = (-(t - now - d), d, v)
                    best = key if best is None or key < best else best
        if best is not None:
            return best[2], nxt
    live = np.flatnonzero((search.dist > 0) & (grid.sensed > 0))
    if live.size == 0:
        return None, nxt
    return int(live[np.lexsort((live, search.dist[live]))[0]]), nxt


# --------------------------------------------------------------------------- the planner


class BinswarmPlanner(Planner):
    name = "binswarm"
    keeps_memory = True
    reads_budget = True  # budget mode trims the routes (the bench runs it with the paper's budget too)
    step_deadline_s = 2.0  # a re-planning decision in budget mode is the slowest; more under load

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.params = BinswarmParams.from_options(self.config.options)
        # above max_cells: the coordinated-frontier decisions, with the frontier planner's knobs
        self.frontier = parse_options(FrontierParams, "frontier", self.config.options)

    @classmethod
    def prepare(cls, progress: Callable[[int, int], None] | None = None) -> None:
        route_kernels.warm_up(progress)

    @classmethod
    def prepared(cls) -> bool:
        return route_kernels_cached()

    def _routing(self, ctx: DecisionContext) -> bool:
        return ctx.belief.searched.size <= self.params.max_cells

    def begin_step(self, token: Token, ctx: DecisionContext) -> None:
        """The first robot of the order re-plans on re-planning steps and hands the plan down."""
        if not self._routing(ctx):
            return
        mem = ctx.memory.get(MEMORY_KEY)
        every = self.params.replan_interval(ctx.belief.searched.size)
        if mem is not None and mem["plan"].tight and ctx.belief.searched.size <= self.params.budget_cells:
            every = self.params.budget_replan_every
        if mem is None or ctx.step % every == 0:
            plan = make_plan(ctx, None if mem is None else mem["plan"], self.params, token.order)
            token.extra[PLAN_KEY] = plan.to_msg()

    def _adopt(self, ctx: DecisionContext, token: Token) -> dict[str, Any]:
        mem = ctx.memory.get(MEMORY_KEY)
        plan = RoutePlan.in_token(token.extra, len(ctx.positions), ctx.belief.searched.shape)
        if plan is not None and (mem is None or plan.step != mem["plan"].step):
            mem = {"plan": plan, "next": 0}
        if mem is None:  # no plan received and none kept (e.g. a restarted robot): plan alone
            mem = {"plan": make_plan(ctx, None, self.params, token.order), "next": 0}
        ctx.memory[MEMORY_KEY] = mem
        return mem

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        if not legal.any():
            return Decision(None)
        if not self._routing(ctx):
            return Decision(*coordinated_move(ctx.belief, ctx.cell, token, legal, self.frontier, ctx.rng))
        b = ctx.belief
        grid = BeliefGrid(b.searched, b.obstacle, True)
        mem = self._adopt(ctx, token)
        here = grid.flat(ctx.cell)
        reach = LazySearch(grid, here)
        target, mem["next"] = target_of(mem["plan"], ctx.robot, mem["next"], grid, reach, ctx.step,
                                        self.params.help)
        search = reach.search
        if target is None:  # nothing left to sense: keep moving (the lowest legal heading)
            return Decision(int(np.flatnonzero(legal)[0]))
        goal = Goal(target, int(search.dist[target]), 0.0)
        heading = first_move(grid, here, goal, search, legal, lambda: ctx.rng(Purpose.TIE))
        path = route(grid, goal, search, heading) if goal.distance <= MAX_PATH else ()
        return Decision(heading, path or (Decision(heading).next_cell(ctx.cell),))
