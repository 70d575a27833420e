"""What Foxglove draws of a run: binswarm's bus messages as foxglove-sdk messages.

One :class:`Scene` serves the live viewer (swarm.net.viewer, fed from the bus as messages come)
and the export (tools.export, fed from a recording in log-time order), so that the live view and
the file agree message for message. The messages are the SDK's own types (protobuf on the wire,
the official ``foxglove.*`` schemas), which the 3D, Plot and Log panels draw:

========================  ======================  ==================================================
topic                     schema                  content
========================  ======================  ==================================================
``/map``                  foxglove.Grid           at the start: ``obstacle`` (uint8 0/1) plus
                                                  ``red/green/blue/alpha`` (obstacles opaque, free
                                                  cells transparent)
``/coverage``             foxglove.Grid           per step: ``searched`` (uint8 0/1), every cell in
                                                  some live robot's 3x3 window so far
``/bin``                  foxglove.Grid           per step: ``activity`` (float32), the BIN every
                                                  robot holds, integrated from the positions
                                                  exactly as the robots do (swarm.core.belief)
``/robot<K>/vbin``        foxglove.Grid           per token: ``activity`` (float32), the virtual BIN
                                                  robot K received from its predecessor (none under
                                                  ``--chains local``: parts carry VBIN patches)
``/robots``               foxglove.SceneUpdate    per step: ``robot/<i>`` (sphere and label),
                                                  ``trail/<i>/<p>`` (its path, 10 steps a piece:
                                                  a step redraws the newest), ``targets`` (found
                                                  so far, on each find); every 50 steps all of it
                                                  (a keyframe); per move: ``plan/<i>`` (the path
                                                  it planned); binswarm: ``route/<i>`` (the
                                                  viewpoints still to visit in the latest plan);
                                                  a robot that died is deleted
``/stats``                JSON (binswarm.Stats)   per step: coverage of all and of free cells, targets
                                                  found, robots alive (the Plot panel's series)
``/events``               foxglove.Log            run start, joins and leaves, refused moves,
                                                  deaths, the run's end
========================  ======================  ==================================================

"Per step" is every step in the export; the live view draws at most a few a second
(:attr:`Scene.min_frame_ns`), the steps between counted but not drawn.

Coordinates: frame ``map``; cell (row, col) is the unit square centred on x = col + 0.5,
y = (H - 1 - row) + 0.5, so the map reads as on paper (row 0 at the top). A Grid's data is
row-major from its origin corner upwards, i.e. grid data row j is map row H - 1 - j.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import foxglove
import numpy as np
from foxglove.channels import GridChannel, LogChannel, SceneUpdateChannel
from foxglove.messages import (Color, CubePrimitive, Duration, Grid, KeyValuePair, LinePrimitive,
                               LinePrimitiveLineType, Log, LogLevel, PackedElementField, PackedElementFieldNumericType, Point3, Pose, Quaternion,
                               SceneEntity, SceneEntityDeletion, SceneEntityDeletionType, SceneUpdate, SpherePrimitive,
                               TextPrimitive, Timestamp, Vector2, Vector3)

from swarm.core.belief import Belief, Observation
from swarm.core.bin import BinParams
from swarm.core.geometry import window_slices
from swarm.core.metrics import reachable_from
from swarm.core.route_plan import PLAN_KEY, RoutePlan
from swarm.net import protocol as P

FRAME = "map"
TOPIC_MAP = "/map"
TOPIC_COVERAGE = "/coverage"
TOPIC_BIN = "/bin"
TOPIC_ROBOTS = "/robots"
TOPIC_STATS = "/stats"
TOPIC_EVENTS = "/events"
TOPICS = [TOPIC_MAP, TOPIC_COVERAGE, TOPIC_BIN, TOPIC_ROBOTS, TOPIC_STATS, TOPIC_EVENTS]  # all but the VBINs

STATS_SCHEMA: dict[str, Any] = {
    "title": "binswarm.Stats", "type": "object",
    "description": "One step of a binswarm run: what the Plot panel draws",
    "properties": {
        "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "step": {"type": "integer", "minimum": 0},
        "coverage": {"type": "number", "description": "searched cells, % of all cells"},
        "free_coverage": {"type": "number", "description": "searched free cells, % of the free cells reachable"},
        "targets_found": {"type": "integer", "minimum": 0},
        "robots_alive": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "step", "coverage", "free_coverage", "targets_found", "robots_alive"],
}

#: one colour per robot (matplotlib's tab10), cycled
PALETTE = [(0.122, 0.467, 0.706), (1.0, 0.498, 0.055), (0.173, 0.627, 0.173), (0.839, 0.153, 0.157),
           (0.580, 0.404, 0.741), (0.549, 0.337, 0.294), (0.890, 0.467, 0.761), (0.498, 0.498, 0.498),
           (0.737, 0.741, 0.133), (0.090, 0.745, 0.812)]

ROBOT_Z = 0.4
ROBOT_SIZE = 0.7
TRAIL_Z = 0.05
PLAN_Z = 0.15
ROUTE_Z = 0.1
MAP_Z = 0.01          # the map sits just above the heatmaps so its obstacles hide them
COVERAGE_Z = 0.0
BIN_Z = -0.01
VBIN_Z = -0.02
TRAIL_PIECE = 10  # steps per trail entity: a step redraws the newest piece only (a finished one is kept)
KEYFRAME = 50  # every this many steps the robots' update holds everything (robots_update)
U8, F32 = PackedElementFieldNumericType.Uint8, PackedElementFieldNumericType.Float32


def topic_vbin(robot: int) -> str:
    return f"/robot{robot}/vbin"


@dataclass
class Out:
    """One message to log: its topic, its log time (ns) and the message (an SDK message, an
    :class:`Update` for ``/robots``, or a dict for the JSON ``/stats`` channel)."""

    topic: str
    t: int
    msg: Any


@dataclass
class Update:
    """A foxglove.SceneUpdate still open: the live viewer sends the updates of one pump as one."""

    entities: list[SceneEntity] = field(default_factory=list)
    deletions: list[SceneEntityDeletion] = field(default_factory=list)

    def then(self, later: "Update") -> "Update":
        return Update([*self.entities, *later.entities], [*self.deletions, *later.deletions])

    def message(self) -> SceneUpdate:
        return SceneUpdate(deletions=self.deletions, entities=self.entities)


# ------------------------------------------------------------------------------ message builders

def stamp(ns: int) -> Timestamp:
    ns = max(int(ns), 0)
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def cell_xy(cell: tuple[int, int] | list[int], height: int) -> tuple[float, float]:
    """Centre of cell (row, col) in the ``map`` frame: x = col + 0.5, y = (H - 1 - row) + 0.5."""
    return float(cell[1]) + 0.5, float(height - 1 - int(cell[0])) + 0.5


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Pose:
    return Pose(position=Vector3(x=float(x), y=float(y), z=float(z)),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))


def _rgba(rgb: tuple[float, float, float], a: float = 1.0) -> Color:
    return Color(r=float(rgb[0]), g=float(rgb[1]), b=float(rgb[2]), a=float(a))


def robot_color(robot: int) -> tuple[float, float, float]:
    return PALETTE[robot % len(PALETTE)]


def grid_message(ts: int, fields: list[tuple[str, PackedElementFieldNumericType, Any]], columns: list[np.ndarray],
                 z: float) -> Grid:
    """One foxglove.Grid from HxW arrays in map orientation (row 0 at the top): ``fields`` are
    (name, NumericType, numpy dtype), packed cell by cell in that order (little-endian), rows
    flipped so grid data row j is map row H - 1 - j."""
    h, w = columns[0].shape
    dtype = np.dtype([(name, np.dtype(dt).newbyteorder("<")) for name, _, dt in fields])
    packed = np.empty((h, w), dtype)
    for (name, _, _), a in zip(fields, columns):
        packed[name] = np.flipud(a)
    return Grid(timestamp=stamp(ts), frame_id=FRAME, pose=_pose(0.0, 0.0, z), column_count=int(w),
                cell_size=Vector2(x=1.0, y=1.0), row_stride=int(w * dtype.itemsize), cell_stride=int(dtype.itemsize),
                fields=[PackedElementField(name=name, offset=int(dtype.fields[name][1]), type=t)
                        for name, t, _ in fields],
                data=packed.tobytes())


def map_grid(ts: int, obstacles: np.ndarray) -> Grid:
    obs = np.asarray(obstacles, bool)
    shade = np.where(obs, 40, 0).astype(np.uint8)
    alpha = np.where(obs, 255, 0).astype(np.uint8)
    return grid_message(ts, [("obstacle", U8, np.uint8), ("red", U8, np.uint8), ("green", U8, np.uint8),
                             ("blue", U8, np.uint8), ("alpha", U8, np.uint8)],
                        [obs.astype(np.uint8), shade, shade, shade, alpha], MAP_Z)


def activity_grid(ts: int, q: np.ndarray, z: float) -> Grid:
    return grid_message(ts, [("activity", F32, np.float32)], [np.asarray(q, np.float32)], z)


def coverage_grid(ts: int, searched: np.ndarray) -> Grid:
    return grid_message(ts, [("searched", U8, np.uint8)], [np.asarray(searched, np.uint8)], COVERAGE_Z)


def log_message(ts: int, level: LogLevel, message: str, name: str) -> Log:
    return Log(timestamp=stamp(ts), level=level, message=message, name=name, file="", line=0)


def _entity(ts: int, eid: str, metadata: dict[str, str] | None = None, **primitives: list) -> SceneEntity:
    return SceneEntity(timestamp=stamp(ts), frame_id=FRAME, id=eid, lifetime=Duration(sec=0, nsec=0),
                       frame_locked=False,
                       metadata=[KeyValuePair(key=k, value=str(v)) for k, v in (metadata or {}).items()],
                       **primitives)


def _line(points: list[tuple[float, float]], z: float, rgb: tuple[float, float, float], alpha: float,
          thickness: float) -> LinePrimitive:
    return LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=_pose(), thickness=float(thickness),
                         scale_invariant=False, points=[Point3(x=x, y=y, z=z) for x, y in points],
                         color=_rgba(rgb, alpha))


def robot_entity(ts: int, robot: int, cell: tuple[int, int], height: int, step: int) -> SceneEntity:
    x, y = cell_xy(cell, height)
    rgb = robot_color(robot)
    size = Vector3(x=ROBOT_SIZE, y=ROBOT_SIZE, z=ROBOT_SIZE)
    return _entity(ts, f"robot/{robot}", {"robot": str(robot), "step": str(step), "cell": f"{cell[0]},{cell[1]}"},
                   spheres=[SpherePrimitive(pose=_pose(x, y, ROBOT_Z), size=size, color=_rgba(rgb))],
                   texts=[TextPrimitive(pose=_pose(x, y, ROBOT_Z + ROBOT_SIZE), billboard=True, font_size=14.0,
                                        scale_invariant=True, color=_rgba((1.0, 1.0, 1.0)), text=str(robot))])


def trail_entity(ts: int, robot: int, trail: list[tuple[int, int]], piece: int, height: int) -> SceneEntity:
    """Piece ``piece`` of a robot's trail: steps ``piece * TRAIL_PIECE`` on, from the cell before
    (so that the pieces join up)."""
    cells = trail[max(piece * TRAIL_PIECE - 1, 0):(piece + 1) * TRAIL_PIECE]
    pts = [cell_xy(c, height) for c in cells]
    lines = [_line(pts, TRAIL_Z, robot_color(robot), 0.8, 0.08)] if len(pts) >= 2 else []
    return _entity(ts, f"trail/{robot}/{piece}", {"robot": str(robot), "cells": str(len(cells))}, lines=lines)


def plan_entity(ts: int, robot: int, here: tuple[int, int], path: list[tuple[int, int]], height: int) -> SceneEntity:
    lines = [_line([cell_xy(c, height) for c in [here, *path]], PLAN_Z, robot_color(robot), 1.0, 0.16)] if path else []
    return _entity(ts, f"plan/{robot}", {"robot": str(robot), "path": json.dumps([list(c) for c in path])},
                   lines=lines)


def route_entity(ts: int, robot: int, here: tuple[int, int], viewpoints: list[tuple[int, int]], height: int,
                 made: int) -> SceneEntity:
    """A binswarm robot's viewpoints still to visit, drawn thinner than the path it plans this step."""
    lines, cubes = [], []
    rgb = robot_color(robot)
    if viewpoints:
        lines = [_line([cell_xy(c, height) for c in [here, *viewpoints]], ROUTE_Z, rgb, 0.5, 0.06)]
        cubes = [CubePrimitive(pose=_pose(*cell_xy(c, height), ROUTE_Z), size=Vector3(x=0.3, y=0.3, z=0.05),
                               color=_rgba(rgb, 0.8)) for c in viewpoints]
    return _entity(ts, f"route/{robot}", {"robot": str(robot), "plan_step": str(made),
                                          "viewpoints": json.dumps([list(c) for c in viewpoints])},
                   lines=lines, cubes=cubes)


def targets_entity(ts: int, found: list[tuple[int, int]], height: int) -> SceneEntity:
    cubes = [CubePrimitive(pose=_pose(*cell_xy(c, height), 0.1), size=Vector3(x=0.35, y=0.35, z=0.2),
                           color=_rgba((1.0, 0.84, 0.0))) for c in found]
    return _entity(ts, "targets", {"found": str(len(found))}, cubes=cubes)


def deletion(ts: int, eid: str) -> SceneEntityDeletion:
    return SceneEntityDeletion(timestamp=stamp(ts), type=SceneEntityDeletionType.MatchingId, id=eid)


def still_sensing(cells: list[tuple[int, int]], searched: np.ndarray) -> list[tuple[int, int]]:
    """The cells whose 3x3 window holds an unsearched cell: the viewpoints a binswarm robot has not
    skipped yet (it passes over those that would sense nothing)."""
    return [c for c in cells if not searched[window_slices(searched.shape, c)].all()]


def done_text(done: P.DoneMsg, last_coverage: float, last_step: int) -> str:
    """The Log line of the run's result (or of its failure)."""
    if not done.ok:
        return f"run failed: {done.reason or 'no reason given'}"
    res = done.result
    cov = res.get("coverage") or [last_coverage]
    final = cov[-1] if isinstance(cov, list) and cov else last_coverage
    targets = res.get("targets")
    total = len(targets) if isinstance(targets, list) else "?"
    return (f"run done: coverage {100 * float(final):.2f} %, targets {res.get('targets_found', '?')}/{total} found, "
            f"{res.get('steps', last_step)} steps")


# ------------------------------------------------------------------------------ the scene

@dataclass
class Scene:
    """A run's view, message by message: each method takes one thing the run said and returns
    what Foxglove should draw of it (:class:`Out`). It keeps what the messages add up to --
    coverage, the BIN, trails, targets found, the latest binswarm plan -- exactly as the robots
    keep their beliefs, so the view needs nothing but the bus."""

    obstacles: np.ndarray
    bin_params: BinParams
    belief: Belief = field(init=False)
    step: int = -1
    positions: list[tuple[int, int]] = field(default_factory=list)
    alive: list[bool] = field(default_factory=list)
    trails: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    pieces: dict[tuple[int, int], SceneEntity] = field(default_factory=dict, repr=False)  # finished trail pieces
    found: set[tuple[int, int]] = field(default_factory=set)
    plan: RoutePlan | None = None
    planned: bool = False  # the run's tokens carry binswarm plans
    #: the live view draws a step at most this often (0: every step, as the export does); a step
    #: with a death, the final one and every keyframe are drawn regardless
    min_frame_ns: int = 0
    framed: bool = True  # the current step was drawn: then its moves and VBINs are too
    last_frame: int | None = None
    shown: dict[int, int] = field(default_factory=dict, repr=False)  # robot -> trail cells drawn so far
    ended: bool = False  # the final step or the result came
    free: np.ndarray | None = field(default=None, repr=False)  # free cells reachable from the starts
    #: whether a topic's messages are wanted (the live view: some client subscribes); what is not
    #: is not built, while the state it would show is kept
    wants: Callable[[str], bool] = field(default=lambda _: True, repr=False)

    def __post_init__(self) -> None:
        self.obstacles = np.asarray(self.obstacles, bool)
        self.belief = Belief.empty(self.obstacles.shape, self.bin_params)

    @property
    def height(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def robots(self) -> int:
        return len(self.positions)

    def log(self, t: int, level: LogLevel, text: str, name: str) -> Out:
        return Out(TOPIC_EVENTS, t, log_message(t, level, text, name))

    def map(self, t: int) -> Out:
        return Out(TOPIC_MAP, t, map_grid(t, self.obstacles))

    def start(self, t: int, meta: dict[str, str], robots: int | str = "?") -> list[Out]:
        """The run's first line and its map."""
        h, w = self.obstacles.shape
        text = (f"run {meta.get('run', '?')}: {meta.get('algorithm', '?')}, {meta.get('robots', robots)} robots, "
                f"{meta.get('steps', '?')} steps on {meta.get('map', '?')} ({w}x{h}), seed {meta.get('seed', '?')}")
        return [self.log(t, LogLevel.Info, text, "binswarm"), self.map(t)]

    def on_step(self, t: int, m: P.StepMsg) -> list[Out]:
        """A step began: the robots sense where they stand (coverage, the BIN), their entities move,
        those that died are deleted, refused moves and deaths are logged."""
        if m.step <= self.step or (self.positions and len(m.positions) != self.robots):
            return []  # an old or foreign step (the live bus can repeat one after a restart)
        out = [self.log(t, LogLevel.Warning, f"step {m.step - 1}: the move of robot {rid} was refused ({reason})",
                        "world") for rid, reason in m.refused]
        was = self.alive or [True] * len(m.positions)
        out += [self.log(t, LogLevel.Error, f"robot {i} died at step {m.step}", "world")
                for i, (a, b) in enumerate(zip(was, m.alive)) if a and not b]
        self.step, self.positions, self.alive = m.step, [tuple(c) for c in m.positions], list(m.alive)
        self.ended = self.ended or m.final
        self.sense()
        died = [i for i, (a, b) in enumerate(zip(was, m.alive)) if a and not b]
        self.framed = (self.last_frame is None or t - self.last_frame >= self.min_frame_ns or m.final or bool(died)
                       or m.step % KEYFRAME == 0)
        drawn = {TOPIC_COVERAGE: lambda: coverage_grid(t, self.belief.searched),
                 TOPIC_BIN: lambda: activity_grid(t, self.belief.Q, BIN_Z),
                 TOPIC_ROBOTS: lambda: self.robots_update(t, died)} if self.framed else {}
        self.last_frame = t if self.framed else self.last_frame
        drawn[TOPIC_STATS] = lambda: self.stats(t)  # every step: the plot's series
        return out + [Out(topic, t, draw()) for topic, draw in drawn.items() if self.wants(topic)]

    def sense(self) -> None:
        """What every live robot senses at its cell this step, into the shared belief (the BIN
        update the robots make after their exchange)."""
        for i, cell in enumerate(self.positions):
            if self.alive[i]:
                rs, cs = window_slices(self.obstacles.shape, cell)
                self.belief.apply(Observation(i, self.step, cell, self.obstacles[rs, cs]))
                self.trails.setdefault(i, []).append(cell)
        self.belief.update_bin()

    def robots_update(self, t: int, died: list[int]) -> Update:
        """The robots where they stand and the newest piece of each trail; every ``KEYFRAME``
        steps all of it (every piece, the targets found), so that a view opened or a replay
        sought mid-run is whole within that many steps, while a step costs the same early and
        late in a long run."""
        kinds = ("robot", "plan", "route") if self.plan is not None else ("robot", "plan")
        deletions = [deletion(t, f"{kind}/{i}") for i in died for kind in kinds]
        keyframe = self.step % KEYFRAME == 0
        entities = []
        for i, cell in enumerate(self.positions):
            trail = self.trails.get(i, [])
            first = 0 if keyframe else self.shown.get(i, 0) // TRAIL_PIECE  # the first piece with a cell not drawn
            pieces = range(first, (len(trail) - 1) // TRAIL_PIECE + 1) if keyframe or self.alive[i] else []
            self.shown[i] = len(trail)
            if self.alive[i]:
                entities.append(robot_entity(t, i, cell, self.height, self.step))
            entities += [self.trail_piece(t, i, trail, piece) for piece in pieces if trail]
        entities += self.routes(t) + ([targets_entity(t, sorted(self.found), self.height)] if keyframe else [])
        return Update(entities, deletions)

    def trail_piece(self, t: int, robot: int, trail: list[tuple[int, int]], piece: int) -> SceneEntity:
        """A piece of a robot's trail; one that is finished (the robot has moved past it) is built
        once and kept for the keyframes."""
        done = self.pieces.get((robot, piece))
        if done is not None:
            return done
        entity = trail_entity(t, robot, trail, piece, self.height)
        if len(trail) > (piece + 1) * TRAIL_PIECE:
            self.pieces[(robot, piece)] = entity
        return entity

    def routes(self, t: int) -> list[SceneEntity]:
        """The live robots' viewpoints still to visit in the latest binswarm plan (none without one)."""
        if self.plan is None:
            return []
        w = int(self.obstacles.shape[1])
        return [route_entity(t, i, cell, still_sensing(self.plan.route_cells(i, w), self.belief.searched),
                             self.height, self.plan.step)
                for i, cell in enumerate(self.positions) if self.alive[i] and i < len(self.plan.routes)]

    def stats(self, t: int) -> dict[str, Any]:
        """The plot's series. Free coverage is SPEC's, as `swarm analyse` and the summary line
        give it: of the free cells reachable from the starts (the first step's cells)."""
        searched = self.belief.searched
        if self.free is None:
            self.free = ~self.obstacles & reachable_from(self.obstacles, self.positions)
        free = self.free
        return {"timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}, "step": self.step,
                "coverage": round(100.0 * float(searched.mean()), 4),
                "free_coverage": round(100.0 * float((searched & free).sum()) / max(int(free.sum()), 1), 4),
                "targets_found": len(self.found), "robots_alive": sum(self.alive)}

    def on_move(self, t: int, m: P.MoveMsg) -> list[Out]:
        """A robot's decision of this step: the path it planned from where it stands."""
        if m.step != self.step or not 0 <= m.robot < self.robots or not self.alive[m.robot] \
                or not self.framed or not self.wants(TOPIC_ROBOTS):
            return []
        entity = plan_entity(t, m.robot, self.positions[m.robot], [tuple(c) for c in m.path], self.height)
        return [Out(TOPIC_ROBOTS, t, Update([entity]))]

    def on_token(self, t: int, m: P.TokenMsg) -> list[Out]:
        """The VBIN a robot received, and the binswarm plan its token hands on (the routes redrawn)."""
        h, w = self.obstacles.shape
        out = []
        if m.vbin_q is not None and len(m.vbin_q) == h * w * 8 and self.framed and self.wants(topic_vbin(m.to)):
            q = np.frombuffer(m.vbin_q, "<f8").reshape(h, w)
            out.append(Out(topic_vbin(m.to), t, activity_grid(t, q, VBIN_Z)))
        if PLAN_KEY in m.extra and self.robots:
            self.planned = True
            plan = RoutePlan.in_token(m.extra, self.robots, (h, w))
            if plan is not None and plan.step == m.step and plan != self.plan:
                self.plan = plan
                if self.framed and self.wants(TOPIC_ROBOTS):
                    out.append(Out(TOPIC_ROBOTS, t, Update(self.routes(t))))
        return out

    def on_targets(self, t: int, cells: list[tuple[int, int]]) -> list[Out]:
        """Targets the step's observations report: drawn once found."""
        new = {tuple(c) for c in cells} - self.found
        if not new:
            return []
        self.found |= new
        if not self.wants(TOPIC_ROBOTS):
            return []
        return [Out(TOPIC_ROBOTS, t, Update([targets_entity(t, sorted(self.found), self.height)]))]

    def on_presence(self, t: int, role: str, alive: bool, ended: bool | None = None) -> list[Out]:
        """A process joined or left; leaving before the run ended is a warning (``ended``: whether
        it had, if the caller knows better than the messages seen so far)."""
        if alive:
            return [self.log(t, LogLevel.Info, f"{role} joined", role)]
        if (self.ended if ended is None else ended) or role in ("recorder", "viewer"):
            return [self.log(t, LogLevel.Info, f"{role} left", role)]
        where = "before the first step" if self.step < 0 else f"at step {self.step}"
        return [self.log(t, LogLevel.Warning, f"{role} left {where}, before the run ended", role)]

    def on_done(self, t: int, m: P.DoneMsg) -> list[Out]:
        self.ended = True
        level = LogLevel.Info if m.ok else LogLevel.Error
        return [self.log(t, level, done_text(m, float(self.belief.searched.mean()), self.step), "world")]


class SceneChannels:
    """The SDK channels a scene's messages go to, made on first use in one context: a WebSocket
    server's (the live view, a replay) or an MCAP writer's (the export)."""

    def __init__(self, context: foxglove.Context) -> None:
        self.context = context
        self.channels: dict[str, Any] = {}
        self.counts: dict[str, int] = {}

    def channel(self, topic: str) -> Any:
        ch = self.channels.get(topic)
        if ch is None:
            if topic == TOPIC_ROBOTS:
                ch = SceneUpdateChannel(topic, context=self.context)
            elif topic == TOPIC_EVENTS:
                ch = LogChannel(topic, context=self.context)
            elif topic == TOPIC_STATS:
                ch = foxglove.Channel(topic, schema=STATS_SCHEMA, message_encoding="json", context=self.context)
            else:
                ch = GridChannel(topic, context=self.context)
            self.channels[topic] = ch
            self.counts[topic] = 0
        return ch

    def open(self, topics: list[str]) -> None:
        """Make these channels now, so that they are advertised before their first message (a
        client subscribes only to what it was told of)."""
        for topic in topics:
            self.channel(topic)

    def log(self, out: Out) -> None:
        msg = out.msg.message() if isinstance(out.msg, Update) else out.msg
        self.channel(out.topic).log(msg, log_time=int(out.t))
        self.counts[out.topic] += 1

    def wanted(self, topic: str) -> bool:
        """Whether a client subscribes to ``topic`` (a channel not made yet is, so that its first
        message makes and advertises it)."""
        ch = self.channels.get(topic)
        return ch is None or ch.has_sinks()

    def close(self) -> None:
        for ch in self.channels.values():
            ch.close()
