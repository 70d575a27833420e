"""A run's inputs resolved from user options: map, starts, targets, step budget, seed.

Everything is reproducible from (map spec, robots, seed, starts, targets): a generated map from
its name, default starts and targets from seeded draws that no robot's decisions consume. The
options and their defaults: docs/conventions.md#scenario-options-and-defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.core.rng import Purpose, rng_for
from world.maps import DEFAULT_STARTS_20x20, GridMap, MapError, load_map, reachable_mask

DEFAULT_MAP = "random:20x20:seed=1"
STEPS_PER_400_CELLS = 45


class ScenarioError(ValueError):
    """A user-input problem; str() is one line naming it (the CLI prints it, exit code 2)."""


@dataclass(frozen=True)
class Scenario:
    """A resolved run setting; robot K starts at ``starts[K]``."""

    grid: GridMap
    starts: np.ndarray  # (N, 2)
    targets: np.ndarray  # (T, 2)
    steps: int
    seed: int

    @property
    def robots(self) -> int:
        return len(self.starts)


def default_steps(height: int, width: int) -> int:
    """The paper's budget: 45 steps per 400 cells (20x20: 45, 40x20: 90, 40x30: 135, 40x40: 180)."""
    return max(1, round(STEPS_PER_400_CELLS * height * width / 400))


def default_targets(height: int, width: int) -> int:
    """Table III uses 60 targets on 20x20; Table IV and everything else 50."""
    return 60 if (height, width) == (20, 20) else 50


def parse_starts(text: str) -> np.ndarray:
    """'r,c;r,c;...' -> (N, 2) int array."""
    cells = []
    for part in text.replace(" ", "").strip(";").split(";"):
        bits = part.split(",")
        if len(bits) != 2:
            raise ScenarioError(f"--starts: {part!r} is not 'row,col'")
        try:
            cells.append((int(bits[0]), int(bits[1])))
        except ValueError:
            raise ScenarioError(f"--starts: {part!r} is not 'row,col' with whole numbers") from None
    if not cells:
        raise ScenarioError("--starts: no cells given")
    return np.array(cells, dtype=np.int64)


def largest_component(grid: GridMap) -> np.ndarray:
    """Free cells of the largest 8-connected free region (starts go there: enclosed pockets of
    public maps would otherwise trap a robot)."""
    free = ~grid.obstacles
    best = np.zeros_like(free)
    left = free.copy()
    while left.any():
        cell = np.argwhere(left)[0]
        comp = reachable_mask(grid, cell[None, :])
        if comp.sum() > best.sum():
            best = comp
        left &= ~comp
    return best


def validate_starts(grid: GridMap, starts: np.ndarray) -> None:
    """Given starts must be inside the map, free and distinct (else one-line ScenarioError)."""
    h, w = grid.obstacles.shape
    seen: set[tuple[int, int]] = set()
    for i, (r, c) in enumerate(starts):
        cell = (int(r), int(c))
        if not (0 <= r < h and 0 <= c < w):
            raise ScenarioError(f"start {cell} of robot {i} is outside the {w}x{h} map (rows 0..{h - 1}, cols 0..{w - 1})")
        if grid.obstacles[r, c]:
            raise ScenarioError(f"start {cell} of robot {i} is on an obstacle")
        if cell in seen:
            raise ScenarioError(f"start {cell} of robot {i} is given twice")
        seen.add(cell)


def draw_cells(mask: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` distinct cells of ``mask`` (row-major candidates, drawn without replacement)."""
    cells = np.argwhere(mask)
    pick = rng.choice(len(cells), size=n, replace=False)
    return cells[pick]


def build_scenario(map_spec: str = DEFAULT_MAP, robots: int | None = None, steps: int | None = None,
                   seed: int = 0, starts: str | np.ndarray | None = None,
                   targets: int | None = None, grid: GridMap | None = None) -> Scenario:
    """Resolve options into a Scenario, or raise ScenarioError/MapError with one clear line.

    Default starts: the paper's cells on the default map with 4 robots, else distinct cells of
    the largest free region (``Purpose.STARTS``); targets: distinct free cells
    (``Purpose.TARGETS``), both drawn at step -1 by robot -1.
    """
    if seed < 0:
        raise ScenarioError(f"--seed must be >= 0, got {seed}")
    if grid is None:
        grid = load_map(map_spec)
    h, w = grid.obstacles.shape
    if isinstance(starts, str):
        starts = parse_starts(starts)
    if starts is not None:
        starts = np.asarray(starts, dtype=np.int64).reshape(-1, 2)
        if robots is not None and robots != len(starts):
            raise ScenarioError(f"--robots {robots} but --starts gives {len(starts)} cells")
        validate_starts(grid, starts)
    n = robots if robots is not None else (len(starts) if starts is not None else 4)
    if n <= 0:
        raise ScenarioError(f"--robots must be >= 1, got {n}")
    free = int((~grid.obstacles).sum())
    if n > free:
        raise ScenarioError(f"--robots {n} is more than the {free} free cells of the map")
    if starts is None:
        if (h, w) == (20, 20) and n == len(DEFAULT_STARTS_20x20) and grid.source == DEFAULT_MAP:
            starts = np.array(DEFAULT_STARTS_20x20, dtype=np.int64)
        else:
            region = largest_component(grid)
            if region.sum() < n:
                raise ScenarioError(f"--robots {n} do not fit in the map's largest free region ({int(region.sum())} cells)")
            starts = draw_cells(region, n, rng_for(seed, -1, -1, Purpose.STARTS))
    steps = default_steps(h, w) if steps is None else steps
    if steps < 0:
        raise ScenarioError(f"--steps must be >= 0, got {steps}")
    t = default_targets(h, w) if targets is None else targets
    if t < 0 or t > free:
        raise ScenarioError(f"--targets must be between 0 and the {free} free cells, got {t}")
    target_cells = draw_cells(~grid.obstacles, t, rng_for(seed, -1, -1, Purpose.TARGETS))
    return Scenario(grid, starts, target_cells, steps, seed)


__all__ = ["DEFAULT_MAP", "MapError", "Scenario", "ScenarioError", "build_scenario", "default_steps",
           "default_targets", "parse_starts"]
