"""The compiled routing kernels: the local search only ever improves routes, keeps every
viewpoint exactly once, respects its work cap and is deterministic (the swarm's paths depend on
that); the rehearsal plays the swarm's order and legality; trims fit their budget; each cell goes
to the viewpoint that covers it first; the greedy cover, its pruning, the tour cut and the nearest
neighbour route equal the numpy code they replaced."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core import route_kernels
from swarm.core.routing import RouteSearch


def chebyshev(points: np.ndarray) -> np.ndarray:
    """Moves between cells of an open 8-connected grid."""
    return np.abs(points[:, None, :] - points[None, :, :]).max(axis=2).astype(np.int64)


@st.composite
def problems(draw):
    robots = draw(st.integers(1, 4))
    viewpoints = draw(st.integers(0, 25))
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    points = rng.integers(0, 30, size=(robots + viewpoints, 2))
    owner = rng.integers(0, robots, size=viewpoints)
    routes = [[robots + k for k in rng.permutation(np.flatnonzero(owner == r)).tolist()] for r in range(robots)]
    return chebyshev(points), robots, routes


def lengths(M: np.ndarray, routes: list[list[int]]) -> list[int]:
    return [int(sum(M[a, b] for a, b in zip([i] + r[:-1], r))) for i, r in enumerate(routes)]


@settings(max_examples=150, deadline=None)
@given(problems(), st.sampled_from([0, 50, 2_000, 100_000]))
def test_search_improves_keeps_every_viewpoint_and_is_deterministic(problem, budget):
    M, robots, routes = problem
    before = lengths(M, routes)
    search = RouteSearch(M, robots, budget)
    out = search.solve([list(r) for r in routes])
    assert sorted(v for r in out for v in r) == sorted(v for r in routes for v in r)
    after = lengths(M, out)
    assert max(after, default=0) <= max(before, default=0)
    assert sorted(after, reverse=True) <= sorted(before, reverse=True)  # the sorted lengths never get worse
    again = RouteSearch(M, robots, budget)
    assert again.solve([list(r) for r in routes]) == out and again.evals == search.evals
    if budget == 0:
        assert out == routes  # no work allowed: nothing moves


def test_search_untangles_a_crossed_route():
    # one robot at 0, viewpoints along a line visited out of order: 2-opt / or-opt put them in order
    points = np.array([[0, 0]] + [[0, x] for x in (5, 1, 4, 2, 3)])
    M = chebyshev(points)
    out = RouteSearch(M, 1, 10_000).solve([[1, 2, 3, 4, 5]])
    assert lengths(M, out) == [5]
    assert out == [[2, 4, 5, 3, 1]]


def test_two_robots_split_the_work():
    # both robots start at the left end; 10 viewpoints in two far clusters: one cluster each
    points = np.array([[0, 0], [0, 0]] + [[0, 20 + k] for k in range(5)] + [[20 + k, 0] for k in range(5)])
    M = chebyshev(points)
    out = RouteSearch(M, 2, 100_000).solve([list(range(2, 12)), []])
    assert sorted(lengths(M, out)) == [24, 24]


def test_fields_are_breadth_first_moves_around_walls():
    # 5x5 padded map: a wall in the middle column with a gap at the bottom
    free = np.zeros((5, 5), bool)
    free[1:4, 1:4] = True
    free[1:3, 2] = False
    d = route_kernels.bfs_fields(free.ravel(), 5, np.array([6], np.int64), 30000)[0].reshape(5, 5)
    assert d[1, 1] == 0 and d[2, 1] == 1 and d[3, 2] == 2 and d[1, 3] == 4 and d[1, 2] == 30000


# --------------------------------------------------------------------------- the compiled rehearsal


def played_by_the_rules(plan, seed: int, limit: int, start_step: int, searched: np.ndarray,
                        positions: list[int]) -> tuple[list[int], list[int | None]]:
    """The rehearsal written with the swarm's own rules: cooperation.decision_order, the legality
    of cooperation.legal_moves (on flat indices), and the plan's move rule as the oracle calls it
    (Plan.step), one robot at a time."""
    from swarm.core.cooperation import decision_order

    geo, n = plan.geo, len(plan.geo.starts)
    pos, searched = list(positions), searched.copy()
    curve, nxt, finish = [int((searched & geo.need).sum())], [0] * n, [None] * n
    for step in range(start_step, start_step + limit):
        if curve[-1] >= int(geo.need.sum()):
            break
        decided: dict[int, int] = {}
        for rid in decision_order(np.array([geo.cell(p) for p in pos]), seed, step):
            blocked = set(decided.values()) | {pos[j] for j in range(n) if j != rid and j not in decided}
            around = pos[rid] + geo.moves
            legal = np.array([bool(geo.passable[c]) and int(c) not in blocked for c in around])
            heading, nxt[rid] = plan.step(rid, nxt[rid], pos[rid], searched, legal, pos)
            if finish[rid] is None and nxt[rid] >= len(plan.routes[rid]):
                finish[rid] = step
            decided[rid] = pos[rid] if heading is None else int(around[heading])
        for rid in range(n):
            pos[rid] = decided[rid]
            geo.sense(searched, pos[rid])
        curve.append(int((searched & geo.need).sum()))
    return curve, finish


def belief_plans(seed: int, robots: int, seen: float, params=None):
    """A generated 16x16 map with a random share ``seen`` of it sensed (only the sensed obstacles
    known, as in a belief), random starts, and binswarm's fresh plans on it, greedy and lanes:
    (geometry, the sensed cells, the plans, the rng)."""
    from swarm.planners.binswarm import BinswarmParams, candidates
    from swarm.core.routing import Geometry
    from world.maps import generate_map

    rng = np.random.default_rng(seed)
    obstacles = generate_map(16, 16, seed).obstacles
    free = np.argwhere(~obstacles)
    starts = free[rng.choice(len(free), robots, replace=False)]
    searched = rng.random(obstacles.shape) < seen
    geo = Geometry(obstacles & searched, starts, searched)
    return geo, searched, candidates(geo, None, True, params or BinswarmParams(), ("greedy", "lanes")), rng


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 5), st.floats(0.0, 0.6), st.booleans())
def test_the_compiled_rehearsal_plays_the_rules(seed, robots, seen, help_others):
    from swarm.planners.binswarm import BinswarmParams
    from swarm.core.routing import rehearse

    geo, searched, plans, rng = belief_plans(seed, robots, seen, BinswarmParams(help=help_others))
    for plan in plans:
        padded, positions, step = geo.pad(searched), [int(s) for s in geo.starts], int(rng.integers(0, 50))
        rh = rehearse(plan, seed, 60, step, padded, positions)
        curve, finish = played_by_the_rules(plan, seed, 60, step, padded, positions)
        assert rh.curve == curve
        assert rh.finish == [f if f is not None else (rh.makespan or len(curve) - 1) for f in finish]


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4), st.integers(0, 60))
def test_trimmed_routes_fit_the_budget_and_keep_only_planned_viewpoints(seed, robots, budget):
    from swarm.core.routing import trim_to_budget

    geo, _, plans, _ = belief_plans(seed, robots, 0.3)
    plan = plans[0]
    trimmed = trim_to_budget(plan, budget)
    planned = [v for r in plan.routes for v in r]
    kept = [v for r in trimmed for v in r]
    assert len(kept) == len(set(kept)) and set(kept) <= set(planned)
    lengths = [sum(plan.leg(a, b) for a, b in zip([int(s)] + r[:-1], r)) for s, r in zip(geo.starts, trimmed)]
    assert max(lengths) <= budget
    full = [sum(plan.leg(a, b) for a, b in zip([int(s)] + r[:-1], r)) for s, r in zip(geo.starts, plan.routes)]
    if max(full) <= budget:
        assert trimmed == plan.routes  # nothing to trim


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 4), st.floats(0.0, 0.6))
def test_each_cell_goes_to_the_viewpoint_that_covers_it_first(seed, robots, seen):
    geo, _, plans, _ = belief_plans(seed, robots, seen)
    plan = plans[-1]
    arrival = {}  # viewpoint -> route time of its visit
    for s, route in zip(geo.starts, plan.routes):
        t, prev = 0, int(s)
        for v in route:
            t += plan.leg(prev, v)
            arrival[v], prev = t, v
    owner = {int(c): v for v, cells in plan.assigned.items() for c in cells.tolist()}
    assert sum(len(c) for c in plan.assigned.values()) == len(owner)  # no cell assigned twice
    for c in np.flatnonzero(geo.need).tolist():
        covering = [v for v in arrival if c - v in set(geo.window.tolist())]
        if covering:
            assert owner[c] == min(covering, key=lambda v: (arrival[v], v))
        else:
            assert c not in owner


# ---------------------------------------------------------------- the compiled viewpoint and route construction
# Each kernel against the plain numpy code it replaced, kept here as the reference.


def reference_greedy(geo, uncovered: np.ndarray) -> list[int]:
    uncovered = uncovered.copy()
    chosen = []
    lo, hi = geo.stride + 1, geo.size - geo.stride - 1
    while uncovered.any():
        gain = np.zeros(geo.size, np.int16)
        for off in geo.window:
            gain[lo:hi] += uncovered[lo + off:hi + off]
        gain[~geo.passable] = -1
        best = int(np.argmax(gain))
        if gain[best] <= 0:
            break
        chosen.append(best)
        uncovered[best + geo.window] = False
    return chosen


def reference_prune(geo, chosen: list[int]) -> list[int]:
    count = np.zeros(geo.size, np.int32)
    for v in chosen:
        count[v + geo.window] += 1
    rank = {v: k for k, v in enumerate(chosen)}
    covers = {v: int(geo.need[v + geo.window].sum()) for v in chosen}
    keep = set(chosen)
    for v in sorted(chosen, key=lambda v: (covers[v], -rank[v])):
        cells = v + geo.window
        cells = cells[geo.need[cells]]
        if (count[cells] >= 2).all():
            keep.discard(v)
            count[v + geo.window] -= 1
    return [v for v in chosen if v in keep]


def reference_cuts(M: np.ndarray, n: int, tour: list[int]) -> list[tuple[int, int]]:
    """Per tour direction, (the smallest makespan, the first cut reaching it) as the old vectorised
    bisection found them, with what the kernel is given."""
    V = len(tour)
    out = []
    for direction in (1, -1):
        t = np.asarray(tour if direction == 1 else tour[::-1])
        edges = M[t, np.roll(t, -1)]
        pref = np.concatenate([[0], np.cumsum(np.concatenate([edges, edges]))])
        D = M[:n][:, t]
        order = sorted(range(n), key=lambda r: (int(np.argmin(D[r])), r))
        first = np.arange(V)

        def cover(T):
            c, ok = first.copy(), np.ones(V, bool)
            for r in order:
                enter = D[r, c % V]
                ok &= enter <= T
                c = np.maximum(np.searchsorted(pref, T - enter + pref[np.minimum(c, 2 * V)], side="right"), first)
            return np.where(ok, c - first, -1)

        lo, hi = 0, int(pref[V]) + int(D.max())
        while lo < hi:
            mid = (lo + hi) // 2
            lo, hi = (lo, mid) if (cover(mid) >= V).any() else (mid + 1, hi)
        got = route_kernels.smallest_cut(pref.astype(np.int64), np.ascontiguousarray(D, np.int64),
                                         np.array(order, np.int64), V)
        out.append(((lo, int(np.flatnonzero(cover(lo) >= V)[0])), got))
    return out


def sensed_map(seed: int, seen: float):
    from swarm.core.routing import Geometry
    from world.maps import generate_map

    rng = np.random.default_rng(seed)
    obstacles = generate_map(14, 18, seed).obstacles
    free = np.argwhere(~obstacles)
    starts = free[rng.choice(len(free), 3, replace=False)]
    searched = rng.random(obstacles.shape) < seen
    return Geometry(obstacles & searched, starts, searched), rng


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.0, 0.9))
def test_greedy_cover_and_prune_equal_their_reference(seed, seen):
    from swarm.core.routing import greedy_complete, prune

    geo, rng = sensed_map(seed, seen)
    picks = greedy_complete(geo, [])
    assert picks == reference_greedy(geo, geo.need)
    covered = np.zeros(geo.size, bool)
    for v in picks:
        covered[v + geo.window] = True
    assert not (geo.need & ~covered).any()  # every cell to cover is covered (each is sensable by construction)
    others = np.setdiff1d(np.flatnonzero(geo.passable), picks)  # viewpoint sets hold each cell once
    redundant = [int(v) for v in rng.permutation(others)[:40]] + picks
    assert prune(geo, redundant) == reference_prune(geo, redundant)
    assert len(prune(geo, redundant)) < len(redundant) or not redundant


@settings(max_examples=60, deadline=None)
@given(problems())
def test_the_tour_split_and_nearest_neighbour_equal_their_reference(problem):
    from swarm.core.routing import split_tour

    M, robots, routes = problem
    tour = [v for r in routes for v in r]
    if tour:
        cuts = reference_cuts(M, robots, tour)
        assert all(tuple(got) == expected for expected, got in cuts)
        arcs = split_tour(M, robots, tour)
        assert sorted(v for r in arcs for v in r) == sorted(tour)
        assert max(lengths(M, arcs)) <= min(expected[0] for expected, _ in cuts)
    free = np.ones(len(M), bool)
    free[:robots] = False
    here, expected = 0, []
    for _ in range(len(M) - robots):
        here = int(np.argmin(np.where(free, M[here], np.iinfo(np.int64).max)))
        expected.append(here)
        free[here] = False
    assert RouteSearch(M, robots, 0).nearest_neighbour() == expected


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10 ** 6), st.integers(2, 12), st.integers(2, 12))
def test_fields_equal_the_wavefront_distances(seed, h, w):
    """The compiled per-viewpoint fields and swarm.core.grid's breadth-first search agree."""
    from swarm.core.grid import PaddedGrid, Search, wavefront

    rng = np.random.default_rng(seed)
    grid = PaddedGrid(rng.random((h, w)) >= 0.3)
    sources = rng.choice(np.flatnonzero(grid.passable), size=min(3, int(grid.passable.sum())), replace=False)
    if sources.size == 0:
        return
    fields = route_kernels.bfs_fields(grid.passable, grid.stride, sources.astype(np.int64), 30000)
    for k, s in enumerate(sources):
        search = Search.empty(grid.size, first_moves=False)
        for _ in wavefront(grid, int(s), search):
            pass
        np.testing.assert_array_equal(fields[k], np.where(search.dist >= 0, search.dist, 30000))
