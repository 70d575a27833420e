"""Compiled inner loops of :mod:`swarm.core.routing`: the distance fields from every viewpoint,
the greedy viewpoint cover and its pruning, the route construction (nearest neighbour, the cut of
a tour into arcs) and local search, each cell's responsible viewpoint, the rehearsal of a plan and
the trim of its routes to a step budget.

Why compiled: a routing re-plan runs these loops over hundreds of viewpoints and thousands of
cells, many times per plan (one distance field per viewpoint, local-search moves weighed at every
position, a rehearsal per candidate plan), which in numpy dominated binswarm's decision time.
numba runs the same steps as plain loops: the same moves in the same order with the same ties and
work cap, so a plan depends only on its inputs. The move rule (:func:`move`) is the one both the
rehearsal and the oracle's decisions use; the rehearsal's order and legality are those of
:func:`swarm.core.cooperation.decision_order` and :func:`swarm.core.cooperation.legal_moves`, which
tests/swarm/core/test_route_kernels.py checks, and the other kernels against their invariants.
The single-source searches (reachable cells, a robot's own wavefront) are not here: they are
:mod:`swarm.core.grid`'s numpy breadth-first search, which needs no compiler.

Compilation is cached on disk (``cache=True``) and :func:`warm_up` triggers it, so a robot
process compiles (or loads the cache) once, at start-up, not inside a timed decision.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

POWER = 12.0  # the objective's exponent (see :func:`delta`)
TOLERANCE = 1e-12  # a move must lower the objective by more than this


@njit(cache=True)
def _neighbours(stride: int) -> np.ndarray:
    """Flat offsets of the 8 neighbours on a padded map of row length ``stride``."""
    return np.array([-stride - 1, -stride, -stride + 1, -1, 1, stride - 1, stride, stride + 1])


@njit(cache=True)
def bfs_fields(passable: np.ndarray, stride: int, sources: np.ndarray, inf: int) -> np.ndarray:
    """Moves on the 8-connected free grid from every source to every flat index of a padded map
    (its border row and column blocked): int16 (S, size), ``inf`` where unreachable."""
    size = passable.size
    dist = np.full((sources.size, size), inf, np.int16)
    queue = np.empty(size, np.int64)
    steps = _neighbours(stride)
    for s in range(sources.size):
        d = dist[s]
        d[sources[s]] = 0
        queue[0] = sources[s]
        head, tail = 0, 1
        while head < tail:
            u = queue[head]
            head += 1
            nxt = d[u] + 1
            for o in steps:
                v = u + o
                if 0 <= v < size and passable[v] and d[v] == inf:
                    d[v] = nxt
                    queue[tail] = v
                    tail += 1
    return dist


# --------------------------------------------------------------------------- viewpoint sets


@njit(cache=True)
def greedy_cover(passable: np.ndarray, window: np.ndarray, stride: int, uncovered: np.ndarray) -> np.ndarray:
    """Greedy set cover: the passable cell whose 3x3 window holds the most ``uncovered`` cells,
    again until none is left or none senses any (ties: the lowest flat index). The gains are
    kept up to date cell by cell instead of recounted per pick. Returns the picks in order."""
    size = passable.size
    lo, hi = stride + 1, size - stride - 1
    left = uncovered.copy()
    gain = np.zeros(size, np.int64)
    for i in range(lo, hi):
        for o in window:
            if left[i + o]:
                gain[i] += 1
    for i in range(size):
        if not passable[i]:
            gain[i] = -1
    picks = []
    while True:
        best = 0
        for i in range(1, size):
            if gain[i] > gain[best]:
                best = i
        if gain[best] <= 0:
            break
        picks.append(best)
        for o in window:
            c = best + o
            if left[c]:
                left[c] = False
                for o2 in window:
                    i = c - o2
                    if lo <= i < hi and passable[i]:
                        gain[i] -= 1
    out = np.empty(len(picks), np.int64)
    for k in range(len(picks)):
        out[k] = picks[k]
    return out


@njit(cache=True)
def prune(chosen: np.ndarray, order: np.ndarray, window: np.ndarray, need: np.ndarray) -> np.ndarray:
    """Which of ``chosen`` to keep: taken in ``order``, a viewpoint goes when every cell to cover
    in its window is covered by at least one other kept viewpoint."""
    count = np.zeros(need.size, np.int64)
    for v in chosen:
        for o in window:
            count[v + o] += 1
    keep = np.ones(chosen.size, np.bool_)
    for k in order:
        v = chosen[k]
        redundant = True
        for o in window:
            if need[v + o] and count[v + o] < 2:
                redundant = False
                break
        if redundant:
            keep[k] = False
            for o in window:
                count[v + o] -= 1
    return keep


@njit(cache=True)
def nearest_neighbour(M: np.ndarray, robots: int) -> np.ndarray:
    """A route from node 0 through every node from ``robots`` on, always to the nearest unvisited
    one (ties: the lowest index)."""
    n = M.shape[0]
    free = np.ones(n, np.bool_)
    free[:robots] = False
    route = np.empty(n - robots, np.int64)
    here = 0
    for k in range(n - robots):
        best = -1
        for j in range(n):
            if free[j] and (best < 0 or M[here, j] < M[here, best]):
                best = j
        route[k] = best
        free[best] = False
        here = best
    return route


@njit(cache=True)
def _reaches(pref: np.ndarray, D: np.ndarray, order: np.ndarray, V: int, T: int, first: int) -> bool:
    """Whether arcs of makespan <= ``T``, the first cut at tour position ``first``, cover the tour."""
    c = first
    for r in order:
        enter = D[r, c % V]
        if enter > T:
            return False
        lim = T - enter + pref[min(c, 2 * V)]
        c = max(int(np.searchsorted(pref, lim, side="right")), first)  # one past the arc's last position
    return c - first >= V


@njit(cache=True)
def smallest_cut(pref: np.ndarray, D: np.ndarray, order: np.ndarray, V: int) -> tuple[int, int]:
    """:func:`swarm.core.routing.split_tour` for one tour direction: (the smallest makespan any first
    cut achieves, found by bisection; the first cut that achieves it)."""
    lo, hi = 0, int(pref[V]) + int(D.max())
    while lo < hi:
        mid = (lo + hi) // 2
        feasible = False
        for f in range(V):
            if _reaches(pref, D, order, V, mid, f):
                feasible = True
                break
        if feasible:
            hi = mid
        else:
            lo = mid + 1
    for f in range(V):
        if _reaches(pref, D, order, V, lo, f):
            return lo, f
    return lo, 0


# --------------------------------------------------------------------------- local search


@njit(cache=True)
def _objective(x: float, top: float) -> float:
    return math.pow(max(x, 0.0) / top, POWER)


@njit(cache=True)
def delta(L: np.ndarray, top: float, a: int, new_a: float, b: int, new_b: float) -> float:
    """Change of the objective sum((L / max L) ** POWER) when route ``a`` gets length ``new_a``
    and route ``b`` (``b == a``: none) ``new_b``; inf where the makespan would grow. A large
    power makes it a smooth stand-in for comparing the sorted lengths: it falls when the longest
    route gets shorter, or when length moves from a long route to a shorter one without making
    the longest longer. ``L``: the lengths plus their offsets, ``top``: max(max L, 1)."""
    other = b != a
    if max(new_a, new_b if other else -np.inf) > top:
        return np.inf
    out = _objective(new_a, top) - _objective(L[a], top)
    return out + (_objective(new_b, top) - _objective(L[b], top) if other else 0.0)


@njit(cache=True)
def route_length(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, i: int) -> int:
    total, prev = 0, i
    for k in range(cnt[i]):
        total += M[prev, rt[i, k]]
        prev = rt[i, k]
    return total


@njit(cache=True)
def _scaled(lengths: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, float]:
    L = lengths.astype(np.float64) + offsets
    return L, max(L.max(), 1.0)


@njit(cache=True)
def _with_start(rt: np.ndarray, cnt: np.ndarray, r: int) -> np.ndarray:
    """Route ``r`` as [its start node r] + its viewpoints: what the moves walk along."""
    seq = np.empty(cnt[r] + 1, np.int64)
    seq[0] = r
    seq[1:] = rt[r, :cnt[r]]
    return seq


@njit(cache=True)
def two_opt(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, i: int, work: np.ndarray, budget: int) -> bool:
    """2-opt on one open route (start fixed, end free), the best reversal per position; in place.
    ``work[0]``: candidate positions looked at so far."""
    seq = _with_start(rt, cnt, i)
    m = seq.size
    improved = False
    k = 1
    while k < m - 1 and work[0] < budget:
        a, b = seq[k - 1], seq[k]
        best, best_j = 0, -1
        for j in range(k + 1, m):
            c = seq[j]
            d = M[a, c] - M[a, b]
            if j < m - 1:
                d += M[b, seq[j + 1]] - M[c, seq[j + 1]]
            if best_j < 0 or d < best:
                best, best_j = d, j
        work[0] += m - k - 1
        if best < 0:
            seq[k:best_j + 1] = seq[k:best_j + 1][::-1].copy()
            improved = True
            continue
        k += 1
    rt[i, :cnt[i]] = seq[1:]
    return improved


@njit(cache=True)
def _positions(rt: np.ndarray, cnt: np.ndarray, M: np.ndarray):
    """Every route as [start] + viewpoints, concatenated: node, successor (-1 at the end), route,
    edge length to the successor, and where each route begins."""
    n = cnt.size
    total = int(cnt.sum()) + n
    U = np.empty(total, np.int64)
    W = np.empty(total, np.int64)
    R = np.empty(total, np.int64)
    E = np.zeros(total, np.int64)
    begin = np.empty(n, np.int64)
    q = 0
    for r in range(n):
        begin[r] = q
        for k in range(cnt[r] + 1):
            U[q] = r if k == 0 else rt[r, k - 1]
            W[q] = rt[r, k] if k < cnt[r] else -1
            R[q] = r
            if W[q] >= 0:
                E[q] = M[U[q], W[q]]
            q += 1
    return U, W, R, E, begin


@njit(cache=True)
def or_opt(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, lengths: np.ndarray, offsets: np.ndarray,
           a: int, max_segment: int, work: np.ndarray, budget: int) -> bool:
    """Relocate a segment of 1..max_segment viewpoints of route ``a`` (maybe reversed) to the
    best position of any route (every size, direction and position weighed; the first best
    wins); repeated along the route. In place."""
    improved = False
    i = 0
    U, W, R, E, begin = _positions(rt, cnt, M)
    while i < cnt[a] and work[0] < budget:
        seqa = _with_start(rt, cnt, a)
        L, top = _scaled(lengths, offsets)
        P = U.size
        best, best_row, best_q = np.inf, -1, -1
        best_a, best_b = 0, 0
        sizes = min(max_segment, cnt[a] - i)
        for size in range(1, sizes + 1):
            p = seqa[i]
            first, last = seqa[i + 1], seqa[i + size]
            gain = M[p, first]
            if i + 1 + size < seqa.size:
                nx = seqa[i + 1 + size]
                gain += M[last, nx] - M[p, nx]
            inner = 0
            for k in range(size - 1):
                inner += M[seqa[i + 1 + k], seqa[i + 2 + k]]
            for rev in range(2):
                x, y = (last, first) if rev else (first, last)
                row = 2 * (size - 1) + rev
                for q in range(P):
                    if R[q] == a and begin[a] + i <= q <= begin[a] + i + size:
                        continue  # an edge touching the segment
                    cost = M[U[q], x] + (M[y, W[q]] - E[q] if W[q] >= 0 else 0)
                    if R[q] == a:
                        na, nb = lengths[a] - gain + cost, lengths[a] + inner + cost
                    else:
                        na, nb = lengths[a] - gain - inner, lengths[R[q]] + inner + cost
                    d = delta(L, top, a, na + offsets[a], R[q], nb + offsets[R[q]])
                    if d < best:
                        best, best_row, best_q, best_a, best_b = d, row, q, na, nb
        work[0] += 2 * sizes * P
        if not best < -TOLERANCE:
            i += 1
            continue
        size, rev = best_row // 2 + 1, best_row % 2
        b, j = R[best_q], best_q - begin[R[best_q]]  # insert after position j of [b] + route b
        piece = seqa[i + 1:i + 1 + size].copy()
        if rev:
            piece = piece[::-1].copy()
        if b == a:
            rest = np.concatenate((seqa[:i + 1], seqa[i + 1 + size:]))
            if j > i:
                j -= size
            new = np.concatenate((rest[:j + 1], piece, rest[j + 1:]))
            rt[a, :cnt[a]] = new[1:]
            lengths[a] = route_length(M, rt, cnt, a)
        else:
            ra = np.concatenate((seqa[1:i + 1], seqa[i + 1 + size:]))
            rb = np.concatenate((rt[b, :j], piece, rt[b, j:cnt[b]]))
            cnt[a] -= size
            cnt[b] += size
            rt[a, :cnt[a]] = ra
            rt[b, :cnt[b]] = rb
            lengths[a], lengths[b] = best_a, best_b
        improved = True
        U, W, R, E, begin = _positions(rt, cnt, M)
    return improved


@njit(cache=True)
def _parts(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, r: int):
    """Route ``r`` as [start] + viewpoints: the sequence, the length of each prefix seq[:k+1],
    the inner length of each suffix seq[k+1:], and each position's successor (-1 at the end)."""
    seq = _with_start(rt, cnt, r)
    m = seq.size
    pref = np.zeros(m, np.int64)
    for k in range(1, m):
        pref[k] = pref[k - 1] + M[seq[k - 1], seq[k]]
    tail = np.zeros(m, np.int64)
    for k in range(m - 1):
        tail[k] = pref[m - 1] - pref[k + 1]
    nxt = np.full(m, -1, np.int64)
    nxt[:m - 1] = seq[1:]
    return seq, pref, tail, nxt


@njit(cache=True)
def two_opt_star(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, lengths: np.ndarray, offsets: np.ndarray,
                 a: int, work: np.ndarray, budget: int) -> bool:
    """Exchange the tails of route ``a`` and another route (the best such exchange); in place."""
    seqa, prefa, taila, nxta = _parts(M, rt, cnt, a)
    L, top = _scaled(lengths, offsets)
    best, best_b, best_i, best_j, best_la, best_lb = np.inf, -1, 0, 0, 0, 0
    for b in range(cnt.size):
        if b == a or work[0] >= budget:
            continue
        seqb, prefb, tailb, nxtb = _parts(M, rt, cnt, b)
        here, here_i, here_j, here_la, here_lb = np.inf, -1, 0, 0, 0
        for i in range(seqa.size):
            for j in range(seqb.size):
                la = prefa[i] + (M[seqa[i], nxtb[j]] if nxtb[j] >= 0 else 0) + tailb[j]
                lb = prefb[j] + (M[nxta[i], seqb[j]] if nxta[i] >= 0 else 0) + taila[i]
                d = delta(L, top, a, la + offsets[a], b, lb + offsets[b])
                if here_i < 0 or d < here:
                    here, here_i, here_j, here_la, here_lb = d, i, j, la, lb
        work[0] += seqa.size * seqb.size
        if here < -TOLERANCE and here < best:
            best, best_b, best_i, best_j, best_la, best_lb = here, b, here_i, here_j, here_la, here_lb
    if best_b < 0:
        return False
    b, i, j = best_b, best_i, best_j
    ra = np.concatenate((rt[a, :i], rt[b, j:cnt[b]]))
    rb = np.concatenate((rt[b, :j], rt[a, i:cnt[a]]))
    cnt[a], cnt[b] = ra.size, rb.size
    rt[a, :cnt[a]] = ra
    rt[b, :cnt[b]] = rb
    lengths[a], lengths[b] = best_la, best_lb
    return True


@njit(cache=True)
def _longest_first(lengths: np.ndarray) -> np.ndarray:
    """Route indices by decreasing length, ties by index."""
    return np.argsort(-lengths, kind="mergesort")


@njit(cache=True)
def search(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, offsets: np.ndarray, max_segment: int,
           work: np.ndarray, budget: int) -> None:
    """Local search from the routes ``rt[r, :cnt[r]]`` (in place) until no move improves or the
    work cap is reached: 2-opt within routes, then or-opt, then 2-opt* between routes, longest
    route first in every pass."""
    n = cnt.size
    lengths = np.empty(n, np.int64)
    for r in range(n):
        lengths[r] = route_length(M, rt, cnt, r)
    improved = True
    while improved and work[0] < budget:
        improved = False
        for a in _longest_first(lengths):
            if two_opt(M, rt, cnt, a, work, budget):
                lengths[a] = route_length(M, rt, cnt, a)
                improved = True
        for a in _longest_first(lengths):
            improved |= or_opt(M, rt, cnt, lengths, offsets, a, max_segment, work, budget)
        if n > 1:
            for a in _longest_first(lengths):
                improved |= two_opt_star(M, rt, cnt, lengths, offsets, a, work, budget)


# --------------------------------------------------------------------------- responsibilities


@njit(cache=True)
def assign(dist: np.ndarray, row_of: np.ndarray, starts: np.ndarray, route_start: np.ndarray, flat: np.ndarray,
           window: np.ndarray, need: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:meth:`swarm.core.routing.Plan.assign`: every cell to cover goes to the viewpoint whose window
    covers it earliest in route time (ties: the lower flat index). Returns the cells of each route
    position (``flat[p]``) in ascending order, concatenated, and where each position's begin."""
    size = need.size
    when = np.full(size, np.iinfo(np.int64).max, np.int64)
    owner = np.full(size, -1, np.int64)
    for i in range(starts.size):
        t, prev = 0, starts[i]
        for k in range(route_start[i], route_start[i + 1]):
            v = flat[k]
            t += dist[row_of[prev], v]
            prev = v
            for w in window:
                c = v + w
                if when[c] > t or (when[c] == t and owner[c] > v):
                    when[c] = t
                    owner[c] = v
    position = np.full(size, -1, np.int64)
    for p in range(flat.size):
        position[flat[p]] = p
    cell_start = np.zeros(flat.size + 1, np.int64)
    for c in range(size):
        if need[c] and owner[c] >= 0:
            cell_start[position[owner[c]] + 1] += 1
    for p in range(flat.size):
        cell_start[p + 1] += cell_start[p]
    cells = np.empty(cell_start[flat.size], np.int64)
    fill = cell_start[:-1].copy()
    for c in range(size):
        if need[c] and owner[c] >= 0:
            q = position[owner[c]]
            cells[fill[q]] = c
            fill[q] += 1
    return cells, cell_start


# --------------------------------------------------------------------------- rehearsal


@njit(cache=True)
def _gain(need: np.ndarray, searched: np.ndarray, window: np.ndarray, cell: int) -> int:
    g = 0
    for w in window:
        if need[cell + w] and not searched[cell + w]:
            g += 1
    return g


@njit(cache=True)
def _pending(p: int, searched: np.ndarray, cells: np.ndarray, cell_start: np.ndarray) -> bool:
    """Whether route position ``p``'s viewpoint still has an assigned cell to sense."""
    for k in range(cell_start[p], cell_start[p + 1]):
        if not searched[cells[k]]:
            return True
    return False


@njit(cache=True)
def _help_target(robot: int, here: int, searched: np.ndarray, positions: np.ndarray, flat: np.ndarray,
                 route_of: np.ndarray, rows: np.ndarray, cells: np.ndarray, cell_start: np.ndarray,
                 dist: np.ndarray, help_others: bool) -> int:
    """:meth:`swarm.core.routing.Plan.help_target` (-1: none)."""
    best, best_ahead, best_mine = -1, 0, 0
    prev_owner, prev_v, eta = -1, -1, 0
    for p in range(flat.size):
        if route_of[p] == robot or not _pending(p, searched, cells, cell_start):
            continue
        v, owner = flat[p], route_of[p]
        mine = np.int64(dist[rows[p], here])
        if help_others:
            # the owner's arrival: from its position to its first pending viewpoint, then leg by leg
            src = positions[owner] if owner != prev_owner else prev_v
            eta = (0 if owner != prev_owner else eta) + np.int64(dist[rows[p], src])
            ahead = eta - mine
        else:
            ahead = 0
        prev_owner, prev_v = owner, v
        if best < 0 or (-ahead, mine, v) < (-best_ahead, best_mine, best):
            best, best_ahead, best_mine = v, ahead, mine
    return best


@njit(cache=True)
def _cleanup_target(here: int, searched: np.ndarray, need: np.ndarray, window: np.ndarray, sources: np.ndarray,
                    dist: np.ndarray, inf: int) -> int:
    """:meth:`swarm.core.routing.Plan.cleanup_target` (-1: none)."""
    best, best_d = -1, inf + 2
    for r in range(sources.size):
        if _gain(need, searched, window, sources[r]) > 0 and dist[r, here] < best_d:
            best, best_d = sources[r], dist[r, here]
    return best


@njit(cache=True)
def _order(cells_r: np.ndarray, cells_c: np.ndarray, first: int) -> np.ndarray:
    """:func:`swarm.core.cooperation.decision_order` after its seeded first draw."""
    n = cells_r.size
    order = np.empty(n, np.int64)
    used = np.zeros(n, np.bool_)
    order[0] = first
    used[first] = True
    for k in range(1, n):
        last = order[k - 1]
        best, best_d = -1, 0
        for i in range(n):
            if used[i]:
                continue
            d = (cells_r[i] - cells_r[last]) ** 2 + (cells_c[i] - cells_c[last]) ** 2
            if best < 0 or d < best_d:
                best, best_d = i, d
        order[k] = best
        used[best] = True
    return order


@njit(cache=True)
def move(rid: int, nxt: int, here: int, legal: np.ndarray, searched: np.ndarray, pos: np.ndarray,
         moves: np.ndarray, window: np.ndarray, need: np.ndarray, tables, help_others: bool, inf: int):
    """A plan's move rule (``tables``: :attr:`swarm.core.routing.Plan.tables`): the robot skips the
    viewpoints of its route whose assigned cells are all searched and heads for the next; with
    its route done, for another robot's pending viewpoint (:func:`_help_target`), failing that
    for the nearest source that still senses something. Of the legal moves, the nearest to the
    target, then the one sensing the most, then the lowest heading. Returns (heading, -1 with
    no legal move; the route position to keep)."""
    route_start, flat, route_of, rows, cells, cell_start, dist, row_of, sources = tables
    if not legal.any():
        return -1, nxt
    nr = route_start[rid + 1] - route_start[rid]
    while nxt < nr and not _pending(route_start[rid] + nxt, searched, cells, cell_start):
        nxt += 1
    if nxt < nr:
        target = flat[route_start[rid] + nxt]
    else:
        target = _help_target(rid, here, searched, pos, flat, route_of, rows, cells, cell_start, dist, help_others)
        if target < 0:
            target = _cleanup_target(here, searched, need, window, sources, dist, inf)
    heading, best_d, best_g = -1, 0, 0
    for h in range(moves.size):
        if not legal[h]:
            continue
        c = here + moves[h]
        d = dist[row_of[target], c] if target >= 0 else 0
        g = _gain(need, searched, window, c)
        if heading < 0 or d < best_d or (d == best_d and g > best_g):
            heading, best_d, best_g = h, d, g
    return heading, nxt


@njit(cache=True)
def rehearse(passable: np.ndarray, need: np.ndarray, moves: np.ndarray, window: np.ndarray, stride: int,
             tables, help_others: bool, inf: int, firsts: np.ndarray, searched: np.ndarray, pos: np.ndarray):
    """:func:`swarm.core.routing.rehearse` for ``firsts.size`` steps (``firsts``: each step's seeded
    first robot); ``searched`` and ``pos`` are updated in place. Returns (the cells to cover
    searched after each step, the steps played + 1 entries of it, each robot's route-done step
    or -1)."""
    route_start = tables[0]
    n = pos.size
    total = 0
    for c in range(need.size):
        if need[c]:
            total += 1
    curve = np.zeros(firsts.size + 1, np.int64)
    for c in range(need.size):
        if need[c] and searched[c]:
            curve[0] += 1
    nxt = np.zeros(n, np.int64)
    finish = np.full(n, -1, np.int64)
    decided = np.empty(n, np.int64)
    done = np.zeros(n, np.bool_)
    cr = np.empty(n, np.int64)
    cc = np.empty(n, np.int64)
    legal = np.zeros(moves.size, np.bool_)
    played = 0
    for k in range(firsts.size):
        if curve[k] >= total:
            break
        for i in range(n):
            cr[i], cc[i] = pos[i] // stride, pos[i] % stride
        done[:] = False
        for rid in _order(cr, cc, firsts[k]):
            here = pos[rid]
            # legal: not into an obstacle or off the map, not into the next cell of a robot decided
            # before, nor the cell of one deciding later
            for h in range(moves.size):
                c = here + moves[h]
                legal[h] = passable[c]
                for j in range(n):
                    if j != rid and ((done[j] and decided[j] == c) or (not done[j] and pos[j] == c)):
                        legal[h] = False
            heading, nxt[rid] = move(rid, nxt[rid], here, legal, searched, pos, moves, window, need, tables,
                                     help_others, inf)
            if finish[rid] < 0 and nxt[rid] >= route_start[rid + 1] - route_start[rid]:
                finish[rid] = k
            decided[rid] = here if heading < 0 else here + moves[heading]
            done[rid] = True
        for rid in range(n):
            pos[rid] = decided[rid]
            for w in window:
                searched[pos[rid] + w] = True
        count = 0
        for c in range(need.size):
            if need[c] and searched[c]:
                count += 1
        curve[k + 1] = count
        played = k + 1
    return curve[:played + 1], finish


# --------------------------------------------------------------------------- budget


@njit(cache=True)
def _route_len(seq: list, dist: np.ndarray, row_of: np.ndarray) -> int:
    total = 0
    for k in range(len(seq) - 1):
        total += dist[row_of[seq[k]], seq[k + 1]]
    return total


@njit(cache=True)
def trim(dist: np.ndarray, row_of: np.ndarray, starts: np.ndarray, route_start: np.ndarray, flat: np.ndarray,
         gains: np.ndarray, budget: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`swarm.core.routing.trim_to_budget` on flat arrays (``gains``: each viewpoint's assigned
    cells, aligned with ``flat``); returns the trimmed routes as (route_start, flat)."""
    n = starts.size
    gain = {}
    for k in range(flat.size):
        gain[flat[k]] = gains[k]
    seqs = []
    for i in range(n):
        seq = [starts[i]]
        for k in range(route_start[i], route_start[i + 1]):
            seq.append(flat[k])
        seqs.append(seq)
    dropped = []
    for seq in seqs:
        total = _route_len(seq, dist, row_of)
        while len(seq) > 1 and total > budget:
            # removing seq[p + 1]: its two edges go, the shortcut seq[p] -> seq[p + 2] comes;
            # the least gain per move saved first, then the most saved, then the lowest index
            best, best_ratio, best_save, best_v = -1, 0.0, 0, 0
            for p in range(len(seq) - 1):
                save = np.int64(dist[row_of[seq[p]], seq[p + 1]])
                if p + 2 < len(seq):
                    save += dist[row_of[seq[p + 1]], seq[p + 2]] - dist[row_of[seq[p]], seq[p + 2]]
                ratio = gain[seq[p + 1]] / max(save, 1)
                v = seq[p + 1]
                if best < 0 or (ratio, -save, v) < (best_ratio, -best_save, best_v):
                    best, best_ratio, best_save, best_v = p, ratio, save, v
            dropped.append(seq.pop(best + 1))
            total -= best_save
    refill = sorted([(-gain[v], v) for v in dropped])  # the most gain first, then the lowest index
    lengths = [_route_len(seq, dist, row_of) for seq in seqs]
    for _, v in refill:
        r = row_of[v]
        best_i, best_p, best_add = -1, 0, 0
        for i in range(n):
            seq = seqs[i]
            # inserting v after position p of the route (its start is p = 0)
            for p in range(len(seq)):
                add = np.int64(dist[r, seq[p]])
                if p + 1 < len(seq):
                    add += dist[r, seq[p + 1]] - dist[row_of[seq[p]], seq[p + 1]]
                if lengths[i] + add <= budget and (best_i < 0 or (add, i, p) < (best_add, best_i, best_p)):
                    best_i, best_p, best_add = i, p, add
        if best_i >= 0:
            seqs[best_i].insert(best_p + 1, v)
            lengths[best_i] += best_add
    out_start = np.zeros(n + 1, np.int64)
    for i in range(n):
        out_start[i + 1] = out_start[i] + len(seqs[i]) - 1
    out = np.empty(out_start[n], np.int64)
    for i in range(n):
        for k in range(1, len(seqs[i])):
            out[out_start[i] + k - 1] = seqs[i][k]
    return out_start, out


def warm_up(progress: Callable[[int, int], None] | None = None) -> None:
    """Compile (or load from the cache) every kernel on a tiny problem; ``progress(done, total)``
    after each of them (the first run of a checkout compiles for half a minute)."""
    passable = np.zeros(16, np.bool_)
    passable[5] = passable[6] = True
    M = np.array([[0, 1, 2, 3], [1, 0, 1, 2], [2, 1, 0, 1], [3, 2, 1, 0]], np.int64)
    rt = np.array([[2, 3], [0, 0]], np.int64)
    none = np.zeros(0, np.int64)
    moves = np.array([-4, -3, -2, -1, 1, 2, 3, 4], np.int64)
    window = np.array([-4, -3, -2, -1, 0, 1, 2, 3, 4], np.int64)
    row_of = np.full(16, -1, np.int64)
    row_of[5] = 0
    row_of[6] = 1
    dist = np.ones((2, 16), np.int16)
    route_start, starts = np.array([0, 1], np.int64), np.array([5], np.int64)
    tables = (route_start, np.array([6], np.int64), np.zeros(1, np.int64), np.ones(1, np.int64), none, np.zeros(2, np.int64),
              dist, row_of, np.array([5, 6], np.int64))
    steps: list[Callable[[], object]] = [
        lambda: bfs_fields(passable, 4, np.array([5], np.int64), 30000),
        lambda: search(M, rt, np.array([2, 0], np.int64), np.zeros(2), 3, np.zeros(1, np.int64), 1000),
        lambda: nearest_neighbour(M, 1),
        lambda: smallest_cut(np.arange(5, dtype=np.int64), M[:1, :2].copy(), np.zeros(1, np.int64), 2),
        lambda: rehearse(passable, passable.copy(), moves, window, 3, tables, True, 30000, np.zeros(2, np.int64),
                         np.zeros(16, np.bool_), starts.copy()),
        lambda: greedy_cover(passable, window, 4, passable.copy()),
        lambda: prune(np.array([5, 6], np.int64), np.array([1, 0], np.int64), window, passable),
        lambda: move(0, 0, 5, np.ones(8, np.bool_), np.zeros(16, np.bool_), starts, moves, window, passable, tables,
                     True, 30000),
        lambda: trim(dist, row_of, starts, route_start, np.array([6], np.int64), np.array([1], np.int64), 0),
        lambda: assign(dist, row_of, starts, route_start, np.array([6], np.int64), window, passable),
    ]
    for done, step in enumerate(steps, 1):
        step()
        if progress is not None:
            progress(done, len(steps))
