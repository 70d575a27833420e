"""Routing over viewpoints: the machinery the known-map ``oracle`` and the online ``binswarm``
planner share.

A robot senses the 3x3 window of its cell, so covering a map means standing, at some time, on
a *viewpoint* of every cell: a free cell whose window holds it. This module holds the pure
pieces (numpy and the numba kernels of :mod:`swarm.core.route_kernels`; no I/O, no clocks) of
planning that on a grid:

* :class:`Geometry`: the padded map of :mod:`swarm.core.grid` with the cells reachable from the
  robots and the cells still to cover;
* :func:`distance_fields`: breadth-first distances from every viewpoint (compiled);
* :func:`viewpoint_sets`: candidate viewpoint sets (greedy set cover; diagonal lanes 5 apart,
  along which every move senses 5 new cells, the maximum);
* :class:`RouteSearch` and :func:`split_tour`: min-makespan multi-robot routes with local search
  (compiled);
* :class:`Plan`: routes plus each cell's responsible viewpoint and the move rule;
* :func:`rehearse`: a plan played out exactly as the simulator runs it (compiled);
* :func:`trim_to_budget`: routes cut to a step budget, keeping the most gain per move.

The oracle plans once on the true map (see its module docstring for the full recipe); binswarm
re-plans on what the robots have sensed, treating unknown cells as free.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from swarm.core import route_kernels
from swarm.core.cooperation import first_in_order
from swarm.core.geometry import dilate
from swarm.core.grid import PaddedGrid, flood

INF = 30000  # distance to an unreachable cell (fits int16)


# --------------------------------------------------------------------------- the map


class Geometry(PaddedGrid):
    """A map to route on (:class:`swarm.core.grid.PaddedGrid`): the robots' starts, the free cells
    reachable from them (``passable``) and the cells still to cover (``need``)."""

    def __init__(self, obstacles: np.ndarray, starts: np.ndarray, searched: np.ndarray | None = None) -> None:
        """``obstacles``: the obstacles to plan around (the true map, or the known ones of a belief,
        every other cell counting as free); ``searched``: cells already sensed, which need no
        viewpoint (None: nothing yet)."""
        obstacles = np.asarray(obstacles, bool)
        super().__init__(~obstacles)
        self.starts = np.array([self.flat((int(r), int(c))) for r, c in starts], dtype=np.int64)
        self.passable = flood(self, self.starts)  # free cells reachable from the starts (8-connected)
        reach = self.passable.reshape(self.height + 2, self.stride)
        self.need = dilate(reach).ravel() & self.pad(np.ones(obstacles.shape, bool))  # cells a robot can sense
        if searched is not None:
            self.need &= ~self.pad(searched)
        self.row, self.col = self.cells(np.arange(self.size)).T  # map coordinates of every flat index

    def sense(self, searched: np.ndarray, index: int) -> None:
        searched[index + self.window] = True


def distance_fields(geo: Geometry, sources: np.ndarray) -> np.ndarray:
    """Breadth-first distances (moves on the 8-connected free grid) from every source to every
    flat index: int16 (S, size), INF where unreachable (compiled: :mod:`swarm.core.route_kernels`)."""
    return route_kernels.bfs_fields(geo.passable, geo.stride, np.asarray(sources, dtype=np.int64), INF)


# --------------------------------------------------------------------------- viewpoint sets


def greedy_complete(geo: Geometry, chosen: list[int]) -> list[int]:
    """``chosen`` and then, until every cell to cover is in some window, the passable cell covering
    the most cells still uncovered (ties: the lowest flat index, a row-major scan; compiled:
    :func:`swarm.core.route_kernels.greedy_cover`)."""
    uncovered = geo.need.copy()
    if chosen:
        uncovered[(np.asarray(chosen, np.int64)[:, None] + geo.window).ravel()] = False
    return list(chosen) + route_kernels.greedy_cover(geo.passable, geo.window, geo.stride, uncovered).tolist()


def prune(geo: Geometry, chosen: list[int]) -> list[int]:
    """Drop viewpoints whose window cells to cover are all covered by other viewpoints, trying the
    ones covering the fewest such cells first (ties: the later chosen)."""
    if not chosen:
        return []
    cells = np.asarray(chosen, np.int64)
    covers = geo.need[cells[:, None] + geo.window].sum(axis=1)
    order = np.lexsort((-np.arange(len(cells)), covers))
    keep = route_kernels.prune(cells, order.astype(np.int64), geo.window, geo.need)
    return cells[keep].tolist()


def lane_runs(geo: Geometry, lane: np.ndarray, step: int, min_run: int) -> list[int]:
    """Passable cells of ``lane`` in unbroken diagonal runs (flat step ``step``) of at least ``min_run`` cells."""
    cells = lane & geo.passable
    keep: list[int] = []
    for v in np.flatnonzero(cells & ~np.roll(cells, step)).tolist():  # run starts
        run = [v]
        while run[-1] + step < geo.size and cells[run[-1] + step]:
            run.append(run[-1] + step)
        if len(run) >= min_run:
            keep.extend(run)
    return sorted(keep)


VIEWPOINT_KINDS = ("greedy", "lanes")


def viewpoint_kinds(text: str, planner: str) -> tuple[str, ...]:
    """A planner's ``viewpoints`` knob ("greedy,lanes") as kinds; ValueError naming an unknown one."""
    kinds = tuple(x for x in text.replace(" ", "").split(",") if x)
    for v in kinds:
        if v not in VIEWPOINT_KINDS:
            raise ValueError(f"{planner}: unknown viewpoint set {v!r} ({', '.join(VIEWPOINT_KINDS)})")
    return kinds


def viewpoint_sets(geo: Geometry, kinds: tuple[str, ...], min_run: int = 3) -> list[tuple[str, list[int]]]:
    """The candidate viewpoint sets, each a list of flat indices, named.

    ``greedy``: greedy set cover from nothing. ``lanes-``/``lanes+``: the cells of the diagonal
    lanes ``(r - c) mod 5 = k`` / ``(r + c) mod 5 = k`` that lie in unbroken runs of at least
    ``min_run`` free cells, completed greedily; of the five offsets ``k`` the one whose lanes cross
    the fewest obstacle cells (ties: the lowest). Every set is pruned of redundant viewpoints.
    """
    out: list[tuple[str, list[int]]] = []
    if "greedy" in kinds:
        out.append(("greedy", prune(geo, greedy_complete(geo, []))))
    if "lanes" in kinds:
        inside = (geo.row >= 0) & (geo.row < geo.height) & (geo.col >= 0) & (geo.col < geo.width)
        for name, key, step in (("lanes-", geo.row - geo.col, geo.stride + 1),
                                ("lanes+", geo.row + geo.col, geo.stride - 1)):
            k = min(range(5), key=lambda k: (int(((key % 5 == k) & inside & ~geo.passable).sum()), k))
            chosen = greedy_complete(geo, lane_runs(geo, key % 5 == k, step, min_run))
            out.append((f"{name}{k}", prune(geo, chosen)))
    return out


# --------------------------------------------------------------------------- routes


class RouteSearch:
    """Min-makespan open routes over nodes 0..N-1 (the robots' starts) and N.. (viewpoints).

    Distances come as a matrix of moves. The local search (2-opt, or-opt, 2-opt*: compiled, in
    :mod:`swarm.core.route_kernels`) weighs every position of a move at once; ``evals`` counts the
    candidate positions looked at, and the search stops at ``budget`` of them (a work cap rather
    than a clock, so the result never depends on the machine). Acceptance: see
    :func:`swarm.core.route_kernels.delta`.
    """

    def __init__(self, matrix: np.ndarray, robots: int, budget: int, max_segment: int = 3) -> None:
        self.M = np.ascontiguousarray(matrix, dtype=np.int64)
        self.n = robots
        self.budget = budget
        self.evals = 0
        self.max_segment = max_segment
        self.offsets = np.zeros(robots)  # added to each route's length in the objective

    def length(self, i: int, route: list[int]) -> int:
        if not route:
            return 0
        seq = np.asarray([i] + route)
        return int(self.M[seq[:-1], seq[1:]].sum())

    # ---- construction
    def construct(self) -> list[list[int]]:
        """A single open route through every viewpoint (from robot 0's start), cut into N arcs."""
        idx = np.concatenate([[0], np.arange(self.n, len(self.M))])
        if self.n == 1:
            return [self.nearest_neighbour()]
        single = RouteSearch(self.M[np.ix_(idx, idx)], 1, self.budget // 2, self.max_segment)
        tour = [int(idx[v]) for v in single.solve()[0]]
        self.evals += single.evals
        return split_tour(self.M, self.n, tour)

    def nearest_neighbour(self) -> list[int]:
        return route_kernels.nearest_neighbour(self.M, self.n).tolist()

    def solve(self, routes: list[list[int]] | None = None) -> list[list[int]]:
        """Improve ``routes`` (None: :meth:`construct` them) until no move helps or the work cap."""
        routes = routes if routes is not None else self.construct()
        table = np.zeros((self.n, max(len(self.M), 1)), np.int64)
        counts = np.array([len(r) for r in routes], np.int64)
        for i, r in enumerate(routes):
            table[i, :len(r)] = r
        work = np.array([self.evals], np.int64)
        route_kernels.search(self.M, table, counts, self.offsets, self.max_segment, work, self.budget)
        self.evals = int(work[0])
        return [table[i, :counts[i]].tolist() for i in range(self.n)]


def split_tour(M: np.ndarray, n: int, tour: list[int]) -> list[list[int]]:
    """Cut a tour (read as a cycle) into ``n`` consecutive arcs, one per robot, each entered at its
    first viewpoint, minimising the longest (start-to-arc distance + arc length). Robots take arcs
    in the cyclic order of their nearest tour positions; both tour directions are tried, and the
    smallest feasible makespan is found by bisection, trying every first cut (compiled:
    :func:`swarm.core.route_kernels.smallest_cut`)."""
    V = len(tour)
    if V == 0:
        return [[] for _ in range(n)]
    best = None
    for direction in (1, -1):
        t = np.asarray(tour if direction == 1 else tour[::-1])
        edges = M[t, np.roll(t, -1)]
        pref = np.concatenate([[0], np.cumsum(np.concatenate([edges, edges]))])
        D = M[:n][:, t]  # (robots, V)
        order = sorted(range(n), key=lambda r: (int(np.argmin(D[r])), r))
        lo, c1 = route_kernels.smallest_cut(pref.astype(np.int64), np.ascontiguousarray(D, np.int64),
                                            np.array(order, np.int64), V)
        if best is None or lo < best[0]:
            best = (lo, t, D, pref, order, c1)
    T, t, D, pref, order, c1 = best
    routes: list[list[int]] = [[] for _ in range(n)]
    c = c1
    for r in order:
        if c >= c1 + V:
            break
        lim = T - D[r, c % V] + pref[c]
        end = min(int(np.searchsorted(pref, lim, side="right")), c1 + V)
        routes[r] = [int(t[k % V]) for k in range(c, end)]
        c = end
    return routes


# --------------------------------------------------------------------------- the plan


@dataclass
class Fields:
    """Breadth-first distance fields from the robots (rows 0..N-1) and from viewpoints, computed
    once for every candidate plan's viewpoints together."""

    sources: np.ndarray  # flat index of each row's source: the starts, then the viewpoints
    dist: np.ndarray  # (sources, cells) int16, INF where unreachable
    row_of: np.ndarray  # flat index -> its row (-1: not a source)

    @classmethod
    def of(cls, geo: Geometry, viewpoints: set[int]) -> "Fields":
        """Fields from the starts and from every viewpoint not on a start (that one is sensed at once)."""
        on_start = set(geo.starts.tolist())
        sources = np.concatenate([geo.starts, np.array(sorted(set(viewpoints) - on_start), dtype=np.int64)])
        row_of = np.full(geo.size, -1, np.int64)
        row_of[sources] = np.arange(len(sources))
        return cls(sources, distance_fields(geo, sources), row_of)

    def matrix(self, nodes: np.ndarray) -> np.ndarray:
        """Moves between route-search nodes (flat indices, each a source), int64."""
        return self.dist[self.row_of[nodes]][:, nodes].astype(np.int64)


class Plan:
    """Routes of viewpoints per robot over the distance fields, each cell's responsible
    viewpoint, and the move rule (compiled: :func:`swarm.core.route_kernels.move`) by which the oracle
    decides and every rehearsal plays."""

    def __init__(self, geo: Geometry, routes: list[list[int]], fields: Fields, help_others: bool) -> None:
        self.geo = geo
        self.routes = [list(r) for r in routes]  # flat indices of viewpoints
        self.fields = fields
        self.help_others = help_others
        self.assign()

    @property
    def dist(self) -> np.ndarray:
        return self.fields.dist

    @property
    def sources(self) -> np.ndarray:
        return self.fields.sources

    def with_routes(self, routes: list[list[int]]) -> "Plan":
        """The same map and distance fields, other routes (e.g. trimmed to a budget)."""
        return Plan(self.geo, routes, self.fields, self.help_others)

    def leg(self, a: int, b: int) -> int:
        return int(self.dist[self.fields.row_of[a], b])

    @cached_property
    def arrivals(self) -> list[list[int]]:
        """Moves from each robot's start to each viewpoint of its route, along the route: a plan
        is measured by them (its longest route) and the token carries them as arrival steps."""
        out = []
        for start, r in zip(self.geo.starts.tolist(), self.routes):
            t, prev, e = 0, start, []
            for v in r:
                t += self.leg(prev, v)
                prev = v
                e.append(t)
            out.append(e)
        return out

    def assign(self) -> None:
        """Each cell to cover goes to the viewpoint whose window covers it earliest in route time
        (compiled: :func:`swarm.core.route_kernels.assign`)."""
        geo, row_of = self.geo, self.fields.row_of
        # every route's viewpoints in order, where each route begins, the route and row of each
        self._flat = np.array([v for r in self.routes for v in r], dtype=np.int64)
        self._route_start = np.cumsum([0] + [len(r) for r in self.routes]).astype(np.int64)
        route_of = np.repeat(np.arange(len(self.routes)), np.diff(self._route_start))
        # each position's assigned cells, concatenated, and where each position's begin
        self._cells, self._cell_start = route_kernels.assign(self.dist, row_of, geo.starts, self._route_start,
                                                             self._flat, geo.window, geo.need)
        #: what the compiled move rule reads (see route_kernels.move)
        self.tables = (self._route_start, self._flat, route_of, row_of[self._flat], self._cells, self._cell_start,
                       self.dist, row_of, self.sources)

    @cached_property
    def assigned(self) -> dict[int, np.ndarray]:
        """Each viewpoint's cells to cover (ascending flat indices)."""
        return {int(v): self._cells[self._cell_start[p]:self._cell_start[p + 1]]
                for p, v in enumerate(self._flat.tolist())}

    def step(self, robot: int, nxt: int, here: int, searched: np.ndarray, legal: np.ndarray,
             positions: list[int]) -> tuple[int | None, int]:
        """The move rule: (heading or None, the route index to keep for next time)."""
        geo = self.geo
        heading, nxt = route_kernels.move(robot, nxt, here, np.asarray(legal, np.bool_), searched,
                                          np.asarray(positions, np.int64), geo.moves, geo.window, geo.need,
                                          self.tables, self.help_others, INF)
        return (None if heading < 0 else int(heading)), int(nxt)


@dataclass
class Rehearsal:
    curve: list[int]  # cells to cover searched after each step (index = step)
    makespan: int | None  # first step with every cell to cover searched
    finish: list[int | None] = None  # per robot: the step by which its own route was done

    def covered_by(self, step: int) -> int:
        return self.curve[min(step, len(self.curve) - 1)]


def rehearse(plan: Plan, seed: int, limit: int, start_step: int = 0, searched: np.ndarray | None = None,
             positions: list[int] | None = None) -> Rehearsal:
    """Play the plan out as the simulator will: the swarm's order, legality and the move rule,
    from ``start_step`` for ``limit`` steps, starting from ``searched`` (padded flat; None: the
    start windows) with the robots at ``positions`` (None: the plan's starts).

    Legality comes from ``plan.geo``: a robot's legal moves only ever concern the cells next to
    it, which it has sensed, so on the true map the belief-based legality of the real run agrees.
    On a belief's map (unknown cells free) this is what the robots expect, not what will happen."""
    geo = plan.geo
    n = len(geo.starts)
    pos = np.array(geo.starts if positions is None else positions, dtype=np.int64)
    if searched is None:
        searched = np.zeros(geo.size, bool)
        for p in pos:
            geo.sense(searched, p)
    else:
        searched = searched.copy()
    firsts = np.array([first_in_order(seed, step, n) for step in range(start_step, start_step + limit)], np.int64)
    curve, finish = route_kernels.rehearse(geo.passable, geo.need, geo.moves, geo.window, geo.stride, plan.tables,
                                           plan.help_others, INF, firsts, searched, pos)
    total = int(geo.need.sum())
    curve = curve.tolist()
    makespan = next((k for k, c in enumerate(curve) if c >= total), None)
    return Rehearsal(curve, makespan, [start_step + int(f) if f >= 0 else (makespan or len(curve) - 1) for f in finish])


# --------------------------------------------------------------------------- budget


def trim_to_budget(plan: Plan, budget: int) -> list[list[int]]:
    """Routes trimmed to fit ``budget`` moves (by the route distances), dropping the viewpoints
    with the least gain (assigned cells) per move saved first, then refilled with the dropped ones
    that fit, most gain first, each where it adds the fewest moves (compiled:
    :func:`swarm.core.route_kernels.trim`)."""
    gains = np.diff(plan._cell_start)  # assigned cells of each route position's viewpoint
    start, flat = route_kernels.trim(plan.dist, plan.fields.row_of, plan.geo.starts, plan._route_start, plan._flat,
                                     gains, int(budget))
    return [flat[start[i]:start[i + 1]].tolist() for i in range(len(plan.routes))]


def best_by_budget(candidates: list[tuple[Plan, Rehearsal]], budget: int, slacks: tuple[float, ...],
                   rehearse_to: Callable[[Plan], Rehearsal]) -> tuple[Plan, Rehearsal]:
    """Of the rehearsed ``candidates``, each as it is and trimmed to route lengths from ``budget``
    up to ``budget * (1 + max(slacks))`` (viewpoints swept on the way make routes shorter than
    planned), the one covering the most cells by ``budget``; ties: untrimmed, then the shorter
    trim, then the earlier candidate. ``rehearse_to`` plays a trimmed plan up to the budget."""
    lengths = sorted({budget + round(budget * f) for f in slacks})
    options = []
    for k, (plan, rh) in enumerate(candidates):
        options.append((rh.covered_by(budget), 0, -k, plan, rh))
        for j, length in enumerate(lengths):
            trimmed = plan.with_routes(trim_to_budget(plan, length))
            trh = rehearse_to(trimmed)
            options.append((trh.covered_by(budget), -j - 1, -k, trimmed, trh))
    best = max(options, key=lambda o: o[:3])
    return best[3], best[4]
