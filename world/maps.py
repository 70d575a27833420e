"""Grid maps: MovingAI reader/writer, the reproducible "complex obstacle" generator, placement.

Conventions: a map is H rows x W columns, indexed ``(row, col)``, row 0 at the top; ``True`` in
:attr:`GridMap.obstacles` marks an obstacle.  Robots move between 8-connected cells with corner
cutting allowed, so every connectivity question here uses plain 8-connectivity (answered by the
breadth-first search of :mod:`swarm.core.grid`), and a robot's sensor sees the 3x3 window around
its cell.

Generated maps are named ``random:WxH`` or ``random:WxH:seed=S`` and are rebuilt from that
name alone: the generator draws only from ``numpy.random.default_rng([seed, W, H, 1])``.

Every user-facing problem is a :class:`MapError` whose text is one line naming the file, the
line when there is one, and the problem, so a CLI can print it as it is.
"""

from __future__ import annotations

import logging
import os
import re
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core.geometry import dilate
from swarm.core.grid import reachable

log = logging.getLogger(__name__)

PASSABLE_CHARS = frozenset(".GS")
OBSTACLE_CHARS = frozenset("@OTW")
MAP_CHARS = PASSABLE_CHARS | OBSTACLE_CHARS
_OBSTACLE_CODES = np.frombuffer("".join(sorted(OBSTACLE_CHARS)).encode("ascii"), dtype=np.uint8)
_HEADER_KEYS = ("type", "height", "width")

RANDOM_PREFIX = "random:"
MIN_RANDOM_SIDE = 3
MAX_RANDOM_SIDE = 2000
_RANDOM_SPEC = re.compile(r"random:(\d+)x(\d+)(?::seed=(\d+))?", re.ASCII)

#: The paper's Section V-A start cells as (row, col); every generated 20x20 map keeps them free
#: so that the default scenario (20x20, 4 robots at these cells) can start there whatever the seed.
DEFAULT_STARTS_20x20: tuple[tuple[int, int], ...] = ((7, 1), (12, 1), (5, 12), (19, 12))

#: Obstacle share of a generated map: the target is drawn uniformly from this range.
OBSTACLE_FRACTION_RANGE = (0.10, 0.15)
_GENERATOR_PURPOSE = 1  # last element of the generator's seed sequence
_LOCAL_MARGIN = 3  # cells around a new shape searched for a way around it
_MAX_CONSECUTIVE_REJECTIONS = 200

Rect = tuple[int, int, int, int]
"""(top, left, height, width) of a filled rectangle; it may stick out of the map (clipped)."""


class MapError(ValueError):
    """A user-facing map problem.

    ``str(e)`` is ONE line naming the file, the line and the problem, e.g.
    ``maps/x.map:7: row has 31 characters, expected 32``, so callers can print it unchanged.
    ``source`` and ``line`` keep the parts for programs.
    """

    def __init__(self, message: str, *, source: str | None = None, line: int | None = None) -> None:
        super().__init__(" ".join(str(message).splitlines()))
        self.source = source
        self.line = line

    @classmethod
    def at(cls, source: str, problem: str, line: int | None = None) -> MapError:
        """Build the canonical ``SOURCE[:LINE]: PROBLEM`` error."""
        where = source if line is None else f"{source}:{line}"
        return cls(f"{where}: {problem}", source=source, line=line)


@dataclass(frozen=True, eq=False)
class GridMap:
    """Ground-truth occupancy of the search area.

    The array is copied and made read-only on construction: maps are shared by the world
    model, planners and metrics, and a stray in-place edit would silently change all of them.
    """

    obstacles: np.ndarray
    source: str

    def __post_init__(self) -> None:
        grid = np.array(self.obstacles, dtype=bool, copy=True)
        if grid.ndim != 2 or grid.shape[0] < 1 or grid.shape[1] < 1:
            raise ValueError(f"obstacles must be a non-empty 2-D array, got shape {grid.shape}")
        grid.flags.writeable = False
        object.__setattr__(self, "obstacles", grid)

    @property
    def height(self) -> int:
        """Number of rows (H)."""
        return int(self.obstacles.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (W)."""
        return int(self.obstacles.shape[1])

    def free_cells(self) -> np.ndarray:
        """(F, 2) int64 array of the free (row, col) cells in row-major order.

        Row-major order makes seeded draws from this list reproducible across runs.
        """
        return np.argwhere(~self.obstacles).astype(np.int64)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GridMap):
            return NotImplemented
        return self.source == other.source and np.array_equal(self.obstacles, other.obstacles)

    def __hash__(self) -> int:
        return hash((self.source, self.obstacles.shape))

    def __repr__(self) -> str:
        share = float(self.obstacles.mean())
        return f"GridMap(source={self.source!r}, {self.width}x{self.height}, obstacles={share:.1%})"


# --------------------------------------------------------------------------- MovingAI format


def parse_map(text: str, name: str) -> GridMap:
    """Parse MovingAI ``.map`` text; ``name`` is used as the source and in error messages.

    Tolerates CRLF, trailing whitespace, a UTF-8 BOM, blank header lines, header keys in any
    order and trailing blank lines; anything else that is off raises :class:`MapError`.
    """
    name = str(name)
    lines = text.split("\n")
    if lines and lines[0].startswith("\ufeff"):
        lines[0] = lines[0][1:]
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise MapError.at(name, "empty file: expected a MovingAI header ('type octile', ...)", 1)
    height, width, map_line = _parse_header(lines, name)
    obstacles = _parse_rows(lines[map_line:], map_line, height, width, name)
    return GridMap(obstacles, name)


def _parse_header(lines: Sequence[str], name: str) -> tuple[int, int, int]:
    """Read the header up to the ``map`` line; return (height, width, index of first row)."""
    values: dict[str, tuple[str, int]] = {}
    for index, raw in enumerate(lines):
        lineno = index + 1
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.lower() == "map":
            return _header_values(values, lineno, name) + (index + 1,)
        parts = stripped.split()
        if len(parts) != 2:
            raise MapError.at(
                name, f"garbled header line {_clip(stripped)!r}: expected 'KEY VALUE' or 'map'", lineno
            )
        key, value = parts[0].lower(), parts[1]
        if key not in _HEADER_KEYS:
            raise MapError.at(
                name, f"unknown header key {_clip(parts[0])!r} (expected type, height, width, map)", lineno
            )
        if key in values:
            raise MapError.at(name, f"duplicate header key {key!r}", lineno)
        values[key] = (value, lineno)
    raise MapError.at(name, "missing 'map' line after the header", len(lines))


def _header_values(values: dict[str, tuple[str, int]], map_lineno: int, name: str) -> tuple[int, int]:
    """Check the collected header fields; errors point at the offending line."""
    for key in _HEADER_KEYS:
        if key not in values:
            raise MapError.at(name, f"header has no {key!r} line before 'map'", map_lineno)
    map_type, type_line = values["type"]
    if map_type.lower() != "octile":
        raise MapError.at(name, f"unsupported map type {_clip(map_type)!r}, expected 'octile'", type_line)
    height = _positive_int(*values["height"], key="height", name=name)
    width = _positive_int(*values["width"], key="width", name=name)
    return height, width


def _positive_int(value: str, lineno: int, *, key: str, name: str) -> int:
    """ASCII digits only: int() would also take '+3', '1_0' and non-ASCII digits."""
    if not (value.isascii() and value.isdigit()) or int(value) < 1:
        raise MapError.at(name, f"{key} must be a positive integer, got {_clip(value)!r}", lineno)
    return int(value)


def _parse_rows(body: Sequence[str], first_index: int, height: int, width: int, name: str) -> np.ndarray:
    """Check the H rows after ``map`` and turn them into the obstacle array."""
    if len(body) < height:
        raise MapError.at(
            name, f"expected {height} map rows, found {len(body)}", first_index + len(body) + 1
        )
    if len(body) > height:
        raise MapError.at(
            name, f"unexpected text after the {height} map rows (header says height {height})",
            first_index + height + 1,
        )
    rows = [raw.rstrip() for raw in body]
    for offset, row in enumerate(rows):
        lineno = first_index + offset + 1
        if len(row) != width:
            raise MapError.at(name, f"row has {len(row)} characters, expected {width}", lineno)
        if not MAP_CHARS.issuperset(row):
            column, char = next((i, c) for i, c in enumerate(row) if c not in MAP_CHARS)
            raise MapError.at(
                name,
                f"invalid character {char!r} at column {column + 1} "
                "(passable: . G S, obstacles: @ O T W)",
                lineno,
            )
    codes = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    return np.isin(codes, _OBSTACLE_CODES)


def _clip(text: str, limit: int = 40) -> str:
    """Keep quoted user text short so an error stays one readable line."""
    return text if len(text) <= limit else text[: limit - 3] + "..."


def read_map(path: str | os.PathLike[str]) -> GridMap:
    """Read a MovingAI map file; every failure (missing, unreadable, not UTF-8) is a MapError."""
    name = os.fspath(path)
    try:
        data = Path(name).read_bytes()
    except FileNotFoundError:
        raise MapError.at(name, "no such file") from None
    except IsADirectoryError:
        raise MapError.at(name, "is a directory, not a map file") from None
    except PermissionError:
        raise MapError.at(name, "permission denied") from None
    except OSError as exc:
        raise MapError.at(name, f"cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise MapError.at(name, f"not UTF-8 text (byte {data[exc.start]:#04x})", line) from None
    return parse_map(text, name)


def format_map(grid: GridMap) -> str:
    """MovingAI text of ``grid`` ('.' free, '@' obstacle); ``parse_map`` reads it back exactly."""
    chars = np.where(grid.obstacles, ord("@"), ord(".")).astype(np.uint8)
    rows = [row.tobytes().decode("ascii") for row in chars]
    header = f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n"
    return header + "\n".join(rows) + "\n"


def write_map(grid: GridMap, path: str | os.PathLike[str]) -> None:
    """Write ``grid`` as a MovingAI file (LF line ends); failures are one-line MapErrors."""
    name = os.fspath(path)
    try:
        with open(name, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(format_map(grid))
    except OSError as exc:
        raise MapError.at(name, f"cannot write: {exc.strerror or exc}") from None


# --------------------------------------------------------------------------- map specs


def parse_random_spec(spec: str) -> tuple[int, int, int]:
    """``random:WxH`` or ``random:WxH:seed=S`` -> (W, H, S); the seed defaults to 0."""
    match = _RANDOM_SPEC.fullmatch(spec)
    if match is None:
        raise MapError.at(spec, "expected random:WxH[:seed=S]")
    width, height = int(match.group(1)), int(match.group(2))
    seed = int(match.group(3)) if match.group(3) is not None else 0
    if not (MIN_RANDOM_SIDE <= width <= MAX_RANDOM_SIDE and MIN_RANDOM_SIDE <= height <= MAX_RANDOM_SIDE):
        raise MapError.at(
            spec, f"width and height must be between {MIN_RANDOM_SIDE} and {MAX_RANDOM_SIDE}, "
            f"got {width}x{height}",
        )
    return width, height, seed


def random_source(width: int, height: int, seed: int) -> str:
    """Canonical name of a generated map, the form recorded in run results."""
    return f"random:{width}x{height}:seed={seed}"


def default_keep_free(width: int, height: int) -> tuple[tuple[int, int], ...]:
    """Cells a generated map of this size keeps free: the paper's starts on 20x20, else none."""
    return DEFAULT_STARTS_20x20 if (width, height) == (20, 20) else ()


def load_map(spec: str | os.PathLike[str]) -> GridMap:
    """Map for a ``--map`` argument: ``random:...`` is generated, anything else is a file.

    A generated 20x20 map keeps :data:`DEFAULT_STARTS_20x20` free (see :func:`generate_map`).
    """
    if isinstance(spec, str) and spec.startswith(RANDOM_PREFIX):
        width, height, seed = parse_random_spec(spec)
        return generate_map(width, height, seed, keep_free=default_keep_free(width, height))
    return read_map(spec)


# --------------------------------------------------------------------------- masks


def _cells_array(cells: Iterable[Sequence[int]] | np.ndarray, grid: GridMap, what: str) -> np.ndarray:
    """Validate a list of (row, col) cells against the map bounds."""
    array = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    inside = (array[:, 0] >= 0) & (array[:, 0] < grid.height) & (array[:, 1] >= 0) & (array[:, 1] < grid.width)
    if not inside.all():
        row, col = array[~inside][0]
        raise ValueError(f"{what} cell ({row}, {col}) is outside the {grid.width}x{grid.height} map {grid.source}")
    return array


def reachable_mask(grid: GridMap, starts: np.ndarray | Sequence[Sequence[int]]) -> np.ndarray:
    """Bool (H, W): free cells 8-connected (corner cutting allowed) to any of ``starts``.

    This is the denominator of free coverage (free cells no robot can reach are not counted).
    A start on an obstacle is a caller bug, so it raises instead of silently reaching nothing.
    """
    cells = _cells_array(starts, grid, "start")
    on_obstacle = grid.obstacles[cells[:, 0], cells[:, 1]]
    if on_obstacle.any():
        row, col = cells[on_obstacle][0]
        raise ValueError(f"start cell ({row}, {col}) is an obstacle in {grid.source}")
    seeds = np.zeros(grid.obstacles.shape, dtype=bool)
    seeds[cells[:, 0], cells[:, 1]] = True
    return reachable(~grid.obstacles, seeds)


def coverable_mask(grid: GridMap) -> np.ndarray:
    """Bool (H, W): cells inside the 3x3 window of some free cell, i.e. ones a robot could sense.

    (Reachability from the starts is a separate question: combine with :func:`reachable_mask`.)
    """
    return dilate(~grid.obstacles)


# --------------------------------------------------------------------------- placement


def _draw_distinct(cells: np.ndarray, n: int, rng: np.random.Generator, what: str, grid: GridMap) -> np.ndarray:
    """n distinct rows of ``cells`` drawn with ``rng`` (the caller's seeded stream)."""
    if n < 0:
        raise ValueError(f"number of {what} must be >= 0, got {n}")
    if n > len(cells):
        raise MapError.at(
            grid.source, f"cannot place {n} {what} on distinct free cells: only {len(cells)} available"
        )
    chosen = rng.choice(len(cells), size=n, replace=False)
    return cells[chosen].astype(np.int64).reshape(n, 2)


def place_starts(
    grid: GridMap,
    n: int,
    rng: np.random.Generator,
    reachable_from: np.ndarray | Sequence[Sequence[int]] | None = None,
) -> np.ndarray:
    """(n, 2) distinct free start cells drawn with ``rng``.

    With ``reachable_from`` (cells), only free cells 8-connected to them are candidates, so a
    swarm is not split across enclosed pockets (as on random-32-32-20).  Too few cells raise a
    :class:`MapError` (a ``ValueError``) naming the map.
    """
    if reachable_from is None:
        candidates = grid.free_cells()
    else:
        candidates = np.argwhere(reachable_mask(grid, reachable_from)).astype(np.int64)
    return _draw_distinct(candidates, n, rng, "starts", grid)


def place_targets(grid: GridMap, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) distinct free target cells drawn with ``rng``; they may coincide with starts.

    Too few free cells raise a :class:`MapError` rather than silently placing fewer targets,
    which would change the meaning of Suc.
    """
    return _draw_distinct(grid.free_cells(), n, rng, "targets", grid)


# --------------------------------------------------------------------------- generator


def generate_map(
    width: int,
    height: int,
    seed: int = 0,
    keep_free: Sequence[tuple[int, int]] | None = None,
) -> GridMap:
    """Reproducible "complex obstacle" map (rooms, narrow passages), named ``random:WxH:seed=S``.

    Shapes — partial rooms and walls (1-2 cells thick) with door gaps of 1-2 cells, L-shapes
    and small blocks — are placed one at a time at random; a shape is rejected when it would
    split the free cells into more than one 8-connected component, leave a cell outside every
    free cell's 3x3 window (so 100 % coverage stays reachable), cover a ``keep_free`` cell, or
    push the obstacle share above 15 %.  Placement stops at a target share drawn from
    [10 %, 15 %]; tiny maps may end with fewer obstacles.

    ``keep_free`` defaults to :func:`default_keep_free`, i.e. the paper's four start cells on
    20x20 maps, which is what :func:`load_map` uses, so ``generate_map(20, 20, 1)`` is the
    default scenario's ``random:20x20:seed=1``.  An explicit other ``keep_free`` gives a map
    that its ``source`` name no longer reproduces.
    """
    if width < 1 or height < 1:
        raise ValueError(f"map size must be positive, got {width}x{height}")
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    keep = default_keep_free(width, height) if keep_free is None else tuple(keep_free)
    started = time.perf_counter()
    rng = np.random.default_rng([seed, width, height, _GENERATOR_PURPOSE])
    builder = _ObstacleBuilder(height, width, _keep_mask(height, width, keep))
    _place_shapes(builder, rng)
    grid = GridMap(builder.obstacles, random_source(width, height, seed))
    log.debug(
        "generated %s: %d obstacle cells (%.1f%%) in %.1f ms", grid.source, builder.count,
        100.0 * builder.count / (width * height), 1e3 * (time.perf_counter() - started),
    )
    return grid


def _keep_mask(height: int, width: int, keep: Sequence[tuple[int, int]]) -> np.ndarray:
    mask = np.zeros((height, width), dtype=bool)
    for row, col in keep:
        if not (0 <= row < height and 0 <= col < width):
            raise ValueError(f"keep_free cell ({row}, {col}) is outside the {width}x{height} map")
        mask[row, col] = True
    return mask


class _ObstacleBuilder:
    """Obstacle array under construction; accepts only shapes that keep the map's invariants.

    Invariants (hold after every accepted shape): all free cells form one 8-connected
    component, every cell is within the 3x3 window of a free cell, and no ``keep`` cell is an
    obstacle.  Both checks are local to the shape, which keeps big maps fast.
    """

    def __init__(self, height: int, width: int, keep: np.ndarray) -> None:
        self.obstacles = np.zeros((height, width), dtype=bool)
        self.keep = keep
        self.count = 0
        self.cap = int(np.floor(OBSTACLE_FRACTION_RANGE[1] * height * width + 1e-9))

    @property
    def shape(self) -> tuple[int, int]:
        return self.obstacles.shape  # type: ignore[return-value]

    def try_add(self, rects: Sequence[Rect]) -> bool:
        """Add the shape if it keeps every invariant; return whether it was added."""
        raster = _rasterize(rects, *self.shape)
        if raster is None:
            return False
        top, left, shape = raster
        box = (slice(top, top + shape.shape[0]), slice(left, left + shape.shape[1]))
        new = shape & ~self.obstacles[box]
        added = int(np.count_nonzero(new))
        if added == 0 or self.count + added > self.cap or (new & self.keep[box]).any():
            return False
        self.obstacles[box] |= new
        if self._coverable_near(top, left, new) and self._connected_near(top, left, new):
            self.count += added
            return True
        self.obstacles[box] &= ~new
        return False

    def _window(self, top: int, left: int, new: np.ndarray, margin: int) -> tuple[slice, slice]:
        height, width = self.shape
        return (
            slice(max(0, top - margin), min(height, top + new.shape[0] + margin)),
            slice(max(0, left - margin), min(width, left + new.shape[1] + margin)),
        )

    def _coverable_near(self, top: int, left: int, new: np.ndarray) -> bool:
        """Only cells within 1 of the new obstacles can lose their last free neighbour."""
        outer = self._window(top, left, new, 2)
        inner = self._window(top, left, new, 1)
        covered = dilate(~self.obstacles[outer])
        rows = slice(inner[0].start - outer[0].start, inner[0].stop - outer[0].start)
        cols = slice(inner[1].start - outer[1].start, inner[1].stop - outer[1].start)
        return bool(covered[rows, cols].all())

    def _connected_near(self, top: int, left: int, new: np.ndarray) -> bool:
        """Free cells stay one component iff the free neighbours of the new cells stay connected.

        (Every component left after removing cells touches them, because the map was connected
        before.)  Checking that inside a window of a few cells around the shape is sufficient
        but conservative: a shape whose only way around is far away is rejected.
        """
        window = self._window(top, left, new, _LOCAL_MARGIN)
        free = ~self.obstacles[window]
        placed = np.zeros_like(free)
        row0, col0 = top - window[0].start, left - window[1].start
        placed[row0 : row0 + new.shape[0], col0 : col0 + new.shape[1]] = new
        border = dilate(placed) & free
        if not border.any():
            return False  # the shape would swallow the last free cells
        seed = np.zeros_like(free)
        seed.flat[int(np.flatnonzero(border)[0])] = True
        reached = reachable(free, seed, targets=border)
        return not (border & ~reached).any()


def _rasterize(rects: Sequence[Rect], height: int, width: int) -> tuple[int, int, np.ndarray] | None:
    """Clip rectangles to the map and paint them into their bounding box (top, left, mask)."""
    clipped = []
    for top, left, rect_h, rect_w in rects:
        r0, r1 = max(0, top), min(height, top + rect_h)
        c0, c1 = max(0, left), min(width, left + rect_w)
        if r0 < r1 and c0 < c1:
            clipped.append((r0, r1, c0, c1))
    if not clipped:
        return None
    top = min(r[0] for r in clipped)
    left = min(r[2] for r in clipped)
    bottom = max(r[1] for r in clipped)
    right = max(r[3] for r in clipped)
    mask = np.zeros((bottom - top, right - left), dtype=bool)
    for r0, r1, c0, c1 in clipped:
        mask[r0 - top : r1 - top, c0 - left : c1 - left] = True
    return top, left, mask


def _place_shapes(builder: _ObstacleBuilder, rng: np.random.Generator) -> None:
    """Add random shapes up to the drawn target share, then top up with small blocks if short.

    The top-up phase exists for maps where big shapes keep being rejected late on, so that maps
    of 20x20 and more still reach the 10 % floor.
    """
    height, width = builder.shape
    cells = height * width
    lower = min(int(np.ceil(OBSTACLE_FRACTION_RANGE[0] * cells - 1e-9)), builder.cap)
    fraction = rng.uniform(*OBSTACLE_FRACTION_RANGE)
    target = int(np.clip(round(fraction * cells), lower, builder.cap))
    _fill(builder, rng, target, _random_shape)
    if builder.count < lower:
        _fill(builder, rng, lower, _small_block)


def _fill(
    builder: _ObstacleBuilder,
    rng: np.random.Generator,
    target: int,
    make: Callable[[np.random.Generator, int, int], list[Rect]],
) -> None:
    """Try shapes from ``make`` until ``target`` obstacle cells or too many rejections in a row."""
    height, width = builder.shape
    rejections = 0
    while builder.count < target and rejections < _MAX_CONSECUTIVE_REJECTIONS:
        if builder.try_add(make(rng, height, width)):
            rejections = 0
        else:
            rejections += 1


def _random_shape(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """One random shape: partial room 30 %, wall 30 %, L-shape 20 %, block 20 %."""
    pick = rng.random()
    if pick < 0.3:
        return _room(rng, height, width)
    if pick < 0.6:
        return _wall(rng, height, width)
    if pick < 0.8:
        return _l_shape(rng, height, width)
    return _block(rng, height, width)


def _thickness(rng: np.random.Generator, height: int, width: int) -> int:
    """Walls are mostly 1 cell thick; 2 on maps big enough that thick walls leave passages."""
    return 2 if min(height, width) >= 16 and rng.random() < 0.25 else 1


def _int(rng: np.random.Generator, low: int, high: int) -> int:
    """Uniform integer in [low, high] (inclusive; ``high < low`` gives ``low``)."""
    return int(rng.integers(low, max(low, high) + 1))


def _door(rng: np.random.Generator, length: int, end_keep: int) -> tuple[int, int] | None:
    """(offset, size) of a 1-2 cell gap leaving ``end_keep`` wall cells at both ends, if any fit."""
    size = _int(rng, 1, 2)
    if length - 2 * end_keep < size:
        size = 1
    if length - 2 * end_keep < size:
        return None
    return _int(rng, end_keep, length - end_keep - size), size


def _segment(start: int, length: int, door: tuple[int, int] | None) -> list[tuple[int, int]]:
    """(start, length) pieces of a straight run, split around an optional door."""
    if door is None:
        return [(start, length)]
    offset, size = door
    return [(start, offset), (start + offset + size, length - offset - size)]


def _run(vertical: bool, start: int, length: int, offset: int, thickness: int) -> Rect:
    """A straight run as a rectangle: along rows when vertical, else along columns."""
    if vertical:
        return (start, offset, length, thickness)
    return (offset, start, thickness, length)


def _wall(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """Straight wall, often with a door; walls may touch the border and form passages with it."""
    thickness = _thickness(rng, height, width)
    vertical = rng.random() < 0.5
    along, across = (height, width) if vertical else (width, height)
    low = max(3, along // 5)
    length = _int(rng, low, min(int(0.6 * along), 24))
    start = _int(rng, 0, along - length)
    offset = _int(rng, 0, across - thickness)
    door = _door(rng, length, 1) if length >= 5 and rng.random() < 0.6 else None
    return [_run(vertical, s, n, offset, thickness) for s, n in _segment(start, length, door) if n > 0]


def _l_shape(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """Two perpendicular arms from a random corner cell, opening in a random direction."""
    thickness = _thickness(rng, height, width)
    longest = min(min(height, width) // 3, 12)
    arm_h, arm_v = _int(rng, 3, longest), _int(rng, 3, longest)
    row, col = _int(rng, 0, height - 1), _int(rng, 0, width - 1)
    down, right = rng.random() < 0.5, rng.random() < 0.5
    top = row if down else row - arm_v + 1
    left = col if right else col - arm_h + 1
    arm_row = row if down else row - thickness + 1
    arm_col = col if right else col - thickness + 1
    return [(arm_row, left, thickness, arm_h), (top, arm_col, arm_v, thickness)]


def _block(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """Small rectangular block, 1-3 by 2-4 cells."""
    short, long_ = _int(rng, 1, 3), _int(rng, 2, 4)
    rect_h, rect_w = (short, long_) if rng.random() < 0.5 else (long_, short)
    return [(_int(rng, 0, height - rect_h), _int(rng, 0, width - rect_w), rect_h, rect_w)]


def _small_block(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """1x1, 1x2 or 2x1 block: fits where larger shapes no longer do."""
    rect_h, rect_w = ((1, 1), (1, 2), (2, 1))[_int(rng, 0, 2)]
    return [(_int(rng, 0, height - rect_h), _int(rng, 0, width - rect_w), rect_h, rect_w)]


def _room(rng: np.random.Generator, height: int, width: int) -> list[Rect]:
    """Rectangular room outline with 0-2 sides left out and 1-2 cell doors in the others."""
    thickness = _thickness(rng, height, width)
    largest = min(min(height, width) // 2, 16)
    room_h, room_w = _int(rng, 5, largest), _int(rng, 5, largest)
    top, left = _int(rng, 0, height - room_h), _int(rng, 0, width - room_w)
    missing_draw = rng.random()
    missing = 0 if missing_draw < 0.3 else (1 if missing_draw < 0.8 else 2)
    dropped = set(int(side) for side in rng.permutation(4)[:missing])
    # side: (vertical, start, length, offset)
    sides = (
        (False, left, room_w, top),
        (False, left, room_w, top + room_h - thickness),
        (True, top, room_h, left),
        (True, top, room_h, left + room_w - thickness),
    )
    kept = [side for index, side in enumerate(sides) if index not in dropped]
    want_door = [rng.random() < 0.6 for _ in kept]
    if missing == 0 and not any(want_door):
        want_door[_int(rng, 0, len(kept) - 1)] = True  # a closed room would only be rejected
    rects: list[Rect] = []
    for (vertical, start, length, offset), door_wanted in zip(kept, want_door):
        door = _door(rng, length, thickness) if door_wanted else None
        rects.extend(
            _run(vertical, s, n, offset, thickness) for s, n in _segment(start, length, door) if n > 0
        )
    return rects
