"""Baseline `arpso`: adaptive robotic PSO with a potential-field fitness on uncovered area [10].

The paper says only that "the potential field function is taken as the fitness function to
guide the robot to search the uncovered area"; this is a reconstruction of A-RPSO (Dadgar,
Jafari and Hamzeh, 2016) on this grid world, its choices documented because they change
results: docs/planners.md#arpso.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from swarm.core.belief import Belief
from swarm.core.cooperation import Cell, Token
from swarm.core.geometry import DIRECTIONS, WINDOW
from swarm.planners.base import Decision, DecisionContext, Planner
from swarm.planners.config import parse_options
from swarm.core.rng import Purpose

BESTS_KEY = "pso_bests"
TIE_TOLERANCE = 1e-9
UNIT_DIRECTIONS = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)


@dataclass(frozen=True)
class ArpsoParams:
    """The reconstruction's knobs; override any with ``PlannerConfig(options={"arpso": {...}})``."""

    attraction_radius: float = 4.0  # R_a
    obstacle_radius: float = 1.5  # R_o (the 8 neighbours)
    robot_radius: float = 5.0  # R_r
    k_obs: float = 0.2
    k_rob: float = 0.5
    c1: float = 1.5  # cognitive
    c2: float = 1.5  # social
    c3: float = 1.0  # obstacle avoidance
    w_ini: float = 1.0
    alpha: float = 0.5  # weight of the evolution-speed factor
    beta: float = 0.2  # weight of the aggregation degree
    w_min: float = 0.2
    w_max: float = 1.0
    v_max: float = 2.0
    v_eps: float = 1e-6
    line_of_sight: bool = True  # an unsearched cell attracts only if no known obstacle is between

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "ArpsoParams":
        return parse_options(cls, "arpso", options)


@lru_cache(maxsize=16)
def disc(radius: float, skip_centre: bool) -> tuple[np.ndarray, np.ndarray]:
    """Integer offsets within ``radius`` and their Euclidean lengths (cached: map-independent)."""
    k = int(np.floor(radius))
    dr, dc = np.mgrid[-k:k + 1, -k:k + 1]
    d = np.sqrt(dr ** 2 + dc ** 2)
    keep = (d <= radius + 1e-9) & ~(skip_centre & (d == 0))
    return np.stack([dr[keep], dc[keep]], axis=1), d[keep]


@lru_cache(maxsize=16)
def sight_lines(radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The attraction disc's offsets, their lengths, and for each the cells strictly between the
    centre and it (sampled along the segment; padded with the centre, which is never blocked)."""
    offsets, d = disc(radius, False)
    lines = []
    for (dr, dc) in offsets.tolist():
        n = 4 * max(abs(dr), abs(dc), 1)
        t = np.arange(1, n) / n
        pts = {(int(np.rint(dr * x)), int(np.rint(dc * x))) for x in t}
        lines.append(sorted(pts - {(0, 0), (dr, dc)}))
    width = max(1, max(len(line) for line in lines))
    between = np.zeros((len(offsets), width, 2), dtype=np.int64)
    for i, line in enumerate(lines):
        if line:
            between[i, :len(line)] = line
    return offsets, d, between


def padded(mask: np.ndarray, pad: int, outside: bool) -> np.ndarray:
    """The mask with a ``pad``-wide ring of ``outside`` so window gathers need no bounds checks."""
    return np.pad(mask, pad, constant_values=outside)


def window_sum(grid: np.ndarray, pad: int, cells: np.ndarray, offsets: np.ndarray,
               weights: np.ndarray) -> np.ndarray:
    """For each cell, sum of weights over the offsets where the padded ``grid`` is True."""
    rows = cells[:, 0:1] + offsets[None, :, 0] + pad
    cols = cells[:, 1:2] + offsets[None, :, 1] + pad
    return (grid[rows, cols] * weights[None, :]).sum(axis=1)


@dataclass(frozen=True)
class Field:
    """One robot's fitness on one belief, vectorised: every method evaluates a (K, 2) array of
    cells at once, so a decision is a handful of small gathers whatever the map size."""

    unsearched: np.ndarray  # padded
    blocked: np.ndarray  # padded: known obstacle or off-map
    walls: np.ndarray  # padded: known obstacle (off-map cells hold nothing to see anyway)
    pad: int
    others: np.ndarray  # (M, 2) the other robots' cells
    params: ArpsoParams

    def attraction(self, cells: np.ndarray) -> np.ndarray:
        offsets, d, between = sight_lines(self.params.attraction_radius)
        weights = 1.0 / (1.0 + d)
        rows = cells[:, 0:1] + offsets[None, :, 0] + self.pad
        cols = cells[:, 1:2] + offsets[None, :, 1] + self.pad
        value = self.unsearched[rows, cols]
        if self.params.line_of_sight:
            br = cells[:, 0, None, None] + between[None, :, :, 0] + self.pad
            bc = cells[:, 1, None, None] + between[None, :, :, 1] + self.pad
            value = value & ~self.walls[br, bc].any(axis=2)
        return (value * weights[None, :]).sum(axis=1) / weights.sum()

    def obstacle(self, cells: np.ndarray) -> np.ndarray:
        offsets, d = disc(self.params.obstacle_radius, True)
        weights = 1.0 / d
        return window_sum(self.blocked, self.pad, cells, offsets, weights) / weights.sum()

    def crowding(self, cells: np.ndarray) -> np.ndarray:
        if len(self.others) == 0:
            return np.zeros(len(cells))
        d = np.sqrt(((cells[:, None, :] - self.others[None, :, :]) ** 2).sum(axis=2))
        return np.clip(1.0 - d / self.params.robot_radius, 0.0, None).sum(axis=1)

    def fitness(self, cells: np.ndarray) -> np.ndarray:
        p = self.params
        return self.attraction(cells) - p.k_obs * self.obstacle(cells) - p.k_rob * self.crowding(cells)


def other_cells(ctx: DecisionContext, token: Token) -> np.ndarray:
    """Where the other robots will be as far as this robot can know: decided next cells, else
    current cells."""
    out = []
    for j in range(len(ctx.positions)):
        if j == ctx.robot:
            continue
        if j in token.decided:
            out.append(token.decided[j])
        elif j in token.order:
            out.append((int(ctx.positions[j][0]), int(ctx.positions[j][1])))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def make_field(belief: Belief, others: np.ndarray, params: ArpsoParams) -> Field:
    """Pad the belief once per decision so every fitness gather is bounds-free."""
    pad = int(np.ceil(max(params.attraction_radius, params.obstacle_radius)))
    return Field(padded(~belief.searched, pad, False), padded(belief.obstacle, pad, True),
                 padded(belief.obstacle, pad, False), pad, others.astype(float), params)


def window_cells(belief: Belief, cell: Cell) -> np.ndarray:
    """The free cells of the 3x3 window around ``cell`` (the cell itself first)."""
    h, w = belief.shape
    cells = np.array(cell) + WINDOW[np.argsort(np.abs(WINDOW).sum(axis=1), kind="stable")]
    inside = (cells[:, 0] >= 0) & (cells[:, 0] < h) & (cells[:, 1] >= 0) & (cells[:, 1] < w)
    cells = cells[inside]
    return cells[~belief.obstacle[cells[:, 0], cells[:, 1]]]


def best_of(field: Field, candidates: np.ndarray) -> tuple[np.ndarray, float]:
    """The candidate with the highest fitness; the earliest wins ties (incumbents go first)."""
    f = field.fitness(candidates)
    i = int(np.flatnonzero(f >= f.max() - TIE_TOLERANCE)[0])
    return candidates[i], float(f[i])


def ratio(a: float, b: float) -> float:
    """min/max of two non-negative numbers, 1 when both vanish (nothing changed)."""
    hi = max(a, b)
    return 1.0 if hi <= TIE_TOLERANCE else min(a, b) / hi


def inertia(h: float, s: float, p: ArpsoParams) -> float:
    """Yang et al.'s dynamic adaptation: w = w_ini - alpha (1 - h) + beta s, clipped."""
    return float(np.clip(p.w_ini - p.alpha * (1.0 - h) + p.beta * s, p.w_min, p.w_max))


def clamp(v: np.ndarray, v_max: float) -> np.ndarray:
    """Limit |v| (PSO's v_max): a robot moves one cell a step, so a huge v only stores momentum."""
    n = float(np.hypot(v[0], v[1]))
    return v if n <= v_max else v * (v_max / n)


def discretise(v: np.ndarray, legal: np.ndarray, rng_factory) -> int:
    """The legal heading closest in angle to ``v``; equal angles by a seeded draw."""
    cos = np.where(legal, UNIT_DIRECTIONS @ v / float(np.hypot(v[0], v[1])), -np.inf)
    best = np.flatnonzero(cos >= cos.max() - TIE_TOLERANCE)
    return int(best[0]) if len(best) == 1 else int(rng_factory().choice(best))


def greedy(field: Field, here: Cell, legal: np.ndarray, rng_factory) -> int:
    """The legal neighbour with the highest fitness (the converged particle's fallback)."""
    options = np.flatnonzero(legal)
    f = field.fitness(np.array(here) + DIRECTIONS[options])
    best = options[f >= f.max() - TIE_TOLERANCE]
    return int(best[0]) if len(best) == 1 else int(rng_factory().choice(best))


def personal_best(field: Field, seen: np.ndarray, memory: dict[str, Any],
                  obstacle: np.ndarray) -> np.ndarray:
    """The old personal best, re-evaluated on the current belief, against the cells seen now
    (the old one first, so it survives ties and the particle does not dither)."""
    old = memory.get("pbest")
    keep = [old] if old is not None and not obstacle[int(old[0]), int(old[1])] else []
    return best_of(field, np.array(keep + seen.tolist(), dtype=np.int64).reshape(-1, 2))[0]


def global_best(field: Field, pool: list[list[int]]) -> np.ndarray:
    """The best of the remembered global best and the swarm's personal bests, by this robot's
    fitness (so a best crowded by the robot that found it is worth less to the others)."""
    return best_of(field, np.array(pool, dtype=np.int64).reshape(-1, 2))[0]


def avoidance_point(field: Field, seen: np.ndarray) -> np.ndarray:
    """RPSO's obstacle-avoidance best: the least repelled free window cell; ``seen[0]`` (the
    robot's own cell) on ties, so the term is zero away from obstacles."""
    rep = field.obstacle(seen)
    return seen[int(np.flatnonzero(rep <= rep.min() + TIE_TOLERANCE)[0])]


class ArpsoPlanner(Planner):
    """One particle per robot: fitness, bests and velocity as in the module docstring."""

    name = "arpso"
    keeps_memory = True

    def __init__(self, config=None) -> None:
        super().__init__(config)
        self.params = ArpsoParams.from_options(self.config.options)  # once: a bad knob fails at construction

    def decide(self, ctx: DecisionContext, token: Token, legal: np.ndarray) -> Decision:
        p = self.params
        mem = ctx.memory
        here = np.array(ctx.cell)
        field = make_field(ctx.belief, other_cells(ctx, token), p)
        bests: list[list[int]] = token.extra.setdefault(BESTS_KEY, [])
        seen = window_cells(ctx.belief, ctx.cell)

        pbest = personal_best(field, seen, mem, ctx.belief.obstacle)
        a_pbest = float(field.attraction(pbest[None])[0])
        pool = ([mem["gbest"]] if "gbest" in mem else []) + bests + [pbest.tolist()]
        gbest = global_best(field, pool)
        robots = np.concatenate([here[None], field.others.astype(np.int64)])
        h = ratio(float(mem.get("pbest_a", a_pbest)), a_pbest)
        s = ratio(float(field.attraction(gbest[None])[0]), float(field.attraction(robots).mean()))
        w = inertia(h, s, p)
        avoid = avoidance_point(field, seen)

        rng = ctx.rng(Purpose.PSO)
        r1, r2, r3 = rng.random(2), rng.random(2), rng.random(2)
        v_old = np.array(mem.get("v", [0.0, 0.0]), dtype=float)
        v = w * v_old + p.c1 * r1 * (pbest - here) + p.c2 * r2 * (gbest - here) + p.c3 * r3 * (avoid - here)
        v = clamp(v, p.v_max)

        mem.update(v=[float(v[0]), float(v[1])], pbest=[int(pbest[0]), int(pbest[1])],
                   pbest_a=a_pbest, gbest=[int(gbest[0]), int(gbest[1])])
        bests.append([int(pbest[0]), int(pbest[1])])
        if not legal.any():
            return Decision(None)
        tie = lambda: ctx.rng(Purpose.TIE)  # noqa: E731
        if float(np.hypot(v[0], v[1])) <= p.v_eps:
            heading = greedy(field, ctx.cell, legal, tie)
        else:
            heading = discretise(v, legal, tie)
        dr, dc = DIRECTIONS[heading]
        return Decision(heading, ((ctx.cell[0] + int(dr), ctx.cell[1] + int(dc)),))
