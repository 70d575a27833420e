"""Compiled inner loops of :mod:`swarm.routing`: the distance fields and the route local search.

Why compiled: a binswarm re-plan on a 40x40 map spends most of its time in these two loops
(about 20 ms of breadth-first search and 14 ms of local search with numpy, per re-plan), which
kept its decisions above 1 ms per robot step. numba runs the same steps as plain loops. The
results are exactly those of the numpy versions they replaced (same moves in the same order, the
same ties, the same work cap), so plans and paths did not change.

Compilation is cached on disk (``cache=True``) and :func:`warm_up` triggers it, so a robot
process compiles (or loads the cache) once, at start-up, not inside a timed decision.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

POWER = 12.0  # the objective's exponent (see :func:`delta`)
TOLERANCE = 1e-12  # a move must lower the objective by more than this


@njit(cache=True)
def bfs_fields(passable: np.ndarray, stride: int, sources: np.ndarray, inf: int) -> np.ndarray:
    """Moves on the 8-connected free grid from every source to every flat index of a padded map
    (its border row and column blocked): int16 (S, size), ``inf`` where unreachable."""
    size = passable.size
    dist = np.full((sources.size, size), inf, np.int16)
    queue = np.empty(size, np.int64)
    steps = np.array([-stride - 1, -stride, -stride + 1, -1, 1, stride - 1, stride, stride + 1])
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
def two_opt(M: np.ndarray, rt: np.ndarray, cnt: np.ndarray, i: int, work: np.ndarray, budget: int) -> bool:
    """2-opt on one open route (start fixed, end free), the best reversal per position; in place.
    ``work[0]``: candidate positions looked at so far."""
    m = cnt[i] + 1
    seq = np.empty(m, np.int64)
    seq[0] = i
    seq[1:] = rt[i, :cnt[i]]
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
        seqa = np.empty(cnt[a] + 1, np.int64)
        seqa[0] = a
        seqa[1:] = rt[a, :cnt[a]]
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
    m = cnt[r] + 1
    seq = np.empty(m, np.int64)
    seq[0] = r
    seq[1:] = rt[r, :cnt[r]]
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


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny problem."""
    passable = np.zeros(16, np.bool_)
    passable[5] = passable[6] = True
    bfs_fields(passable, 4, np.array([5], np.int64), 30000)
    M = np.array([[0, 1, 2, 3], [1, 0, 1, 2], [2, 1, 0, 1], [3, 2, 1, 0]], np.int64)
    rt = np.array([[2, 3], [0, 0]], np.int64)
    search(M, rt, np.array([2, 0], np.int64), np.zeros(2), 3, np.zeros(1, np.int64), 1000)
