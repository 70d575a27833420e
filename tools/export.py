"""`swarm export FILE --foxglove OUT.mcap`: what the Foxglove app draws, from a binswarm recording.

A recording (tools/recording.py) holds the bus traffic as schemaless msgpack, which Foxglove can
only list and plot. This rewrites it into channels with the well-known ``foxglove.*`` schemas
(message encoding ``json``, schema encoding ``jsonschema``, binary fields base64), which the 3D,
Image and Log panels draw:

========================  ======================  ==================================================
topic                     schema                  content
========================  ======================  ==================================================
``/map``                  foxglove.Grid           once, at the start: field ``obstacle`` (uint8 0/1)
                                                  plus ``red/green/blue/alpha`` (uint8) so obstacles
                                                  are opaque and free cells transparent
``/coverage``             foxglove.Grid           per step: ``searched`` (uint8 0/1), recomputed from
                                                  the paths (``swarm.core.metrics.searched_after``)
``/bin``                  foxglove.Grid           per step: ``activity`` (float32), the BIN every
                                                  robot holds (identical under full sharing),
                                                  recomputed exactly from the paths
                                                  (``swarm.sim.bin_snapshots_from_paths``)
``/robot<K>/vbin``        foxglove.Grid           per token: ``activity`` (float32), the virtual BIN
                                                  robot K received from its predecessor (none under
                                                  ``--chains local``: the robots hand on parts,
                                                  ``robot/K/part/J``, VBIN patches, not a VBIN)
``/robots``               foxglove.SceneUpdate    per step: entity ``robot/<i>`` (sphere + label at
                                                  the robot's cell), ``plan/<i>`` (line strip of the
                                                  path it planned this step), ``trail/<i>`` (its
                                                  trajectory so far), ``targets`` (targets found so
                                                  far); for ``binswarm`` runs also ``route/<i>`` (line
                                                  strip and markers: the viewpoints of its route in
                                                  the swarm's latest plan that still sense something);
                                                  a robot that died is deleted
``/events``               foxglove.Log            run start, liveliness joins/leaves, refused moves,
                                                  deaths, truncation, run done
========================  ======================  ==================================================

Coordinates: frame ``map``; cell (row, col) is the unit square centred on
x = col + 0.5, y = (H - 1 - row) + 0.5, so the map reads as on paper (row 0 at the top, not
mirrored). A Grid's data is row-major from its origin corner (0, 0) upwards, i.e. grid data row
j is map row H - 1 - j. Every message of step k carries (as its log time and its ``timestamp``)
the log time of the world's step-k message; events carry their own record's log time.

Truncated recordings export everything up to the last step whose step message survived.
"""

from __future__ import annotations

import argparse
import base64
import heapq
import json
import logging
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from swarm import __version__
from swarm.core.geometry import window_slices
from swarm.core.metrics import searched_after
from swarm.net import protocol as P
from swarm.planners.binswarm import PLAN_KEY, RoutePlan
from swarm.planners.config import PlannerConfig, config_from_dict
from swarm.sim import bin_snapshots_from_paths
from tools.commands import check_output
from tools.recording import (Logged, Recording, RecordingError, RunIndex, inside_of, read_recording, run_result,
                             step_ranges, track_of, trusted_result)

log = logging.getLogger(__name__)

FRAME = "map"
JSON = "json"
JSONSCHEMA = "jsonschema"

# foxglove.NumericType
UNKNOWN, UINT8, INT8, UINT16, INT16, UINT32, INT32, FLOAT32, FLOAT64 = range(9)
# foxglove.LogLevel
LOG_UNKNOWN, LOG_DEBUG, LOG_INFO, LOG_WARNING, LOG_ERROR, LOG_FATAL = range(6)
# foxglove.SceneEntityDeletionType
DELETE_MATCHING_ID, DELETE_ALL = 0, 1
# foxglove.LineType
LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2

TOPIC_MAP = "/map"
TOPIC_COVERAGE = "/coverage"
TOPIC_BIN = "/bin"
TOPIC_ROBOTS = "/robots"
TOPIC_EVENTS = "/events"
FINAL_SLACK_NS = 500_000_000  # see _events: how far a robot's departure may precede the final event

GRID = "foxglove.Grid"
SCENE_UPDATE = "foxglove.SceneUpdate"
LOG = "foxglove.Log"


def topic_vbin(robot: int) -> str:
    return f"/robot{robot}/vbin"


# ------------------------------------------------------------------------------ JSON schemas
# Trimmed (descriptions shortened) but structurally faithful copies of foxglove/schemas
# schemas/jsonschema/{Grid,SceneUpdate,Log}.json: same titles, property names, types, enums.

def _time(desc: str, duration: bool = False) -> dict:
    sec: dict[str, Any] = {"type": "integer"} if duration else {"type": "integer", "minimum": 0}
    return {"type": "object", "title": "duration" if duration else "time",
            "properties": {"sec": sec, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
            "description": desc}


def _obj(title: str, desc: str, props: dict[str, Any]) -> dict:
    return {"title": title, "description": desc, "type": "object", "properties": props}


def _num(desc: str) -> dict:
    return {"type": "number", "description": desc}


def _vector3(desc: str = "Point denoting position in 3D space") -> dict:
    return _obj("foxglove.Vector3", desc, {k: _num(f"{k} coordinate length") for k in "xyz"})


def _point3() -> dict:
    return _obj("foxglove.Point3", "A point representing a position in 3D space",
                {k: _num(f"{k} coordinate position") for k in "xyz"})


def _quaternion() -> dict:
    return _obj("foxglove.Quaternion", "Quaternion denoting orientation in 3D space",
                {k: _num(f"{k} value") for k in "xyzw"})


def _pose(desc: str) -> dict:
    return _obj("foxglove.Pose", desc, {"position": _vector3(), "orientation": _quaternion()})


def _color(desc: str) -> dict:
    names = {"r": "Red", "g": "Green", "b": "Blue", "a": "Alpha"}
    return _obj("foxglove.Color", desc, {k: _num(f"{v} value between 0 and 1") for k, v in names.items()})


def _enum(title: str, desc: str, values: list[str]) -> dict:
    return {"title": title, "description": desc, "oneOf": [{"title": v, "const": i} for i, v in enumerate(values)]}


def _array(items: dict, desc: str) -> dict:
    return {"type": "array", "items": items, "description": desc}


def _indices() -> dict:
    return _array({"type": "integer", "minimum": 0}, "Indices into the `points` and `colors` attribute arrays")


GRID_SCHEMA: dict[str, Any] = {
    "title": GRID,
    "description": "A 2D grid of data",
    "$comment": "Generated by https://github.com/foxglove/schemas (trimmed copy)",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of grid"),
        "frame_id": {"type": "string", "description": "Frame of reference"},
        "pose": _pose("Origin of grid's corner relative to frame of reference; grid is positioned in the x-y plane "
                      "relative to this origin"),
        "column_count": {"type": "integer", "minimum": 0, "description": "Number of grid columns"},
        "cell_size": _obj("foxglove.Vector2", "Size of single grid cell along x and y axes, relative to `pose`",
                          {k: _num(f"{k} coordinate length") for k in "xy"}),
        "row_stride": {"type": "integer", "minimum": 0, "description": "Number of bytes between rows in `data`"},
        "cell_stride": {"type": "integer", "minimum": 0,
                        "description": "Number of bytes between cells within a row in `data`"},
        "fields": _array(_obj("foxglove.PackedElementField",
                              "A field present within each element in a byte array of packed elements.", {
                                  "name": {"type": "string", "description": "Name of the field"},
                                  "offset": {"type": "integer", "minimum": 0,
                                             "description": "Byte offset from start of data buffer"},
                                  "type": _enum("foxglove.NumericType", "Type of data in the field. Integers are "
                                                "stored using little-endian byte order.",
                                                ["UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32",
                                                 "FLOAT32", "FLOAT64"]),
                              }),
                         "Fields in `data`. `red`, `green`, `blue`, and `alpha` are optional for customizing the "
                         "grid's color."),
        "data": {"type": "string", "contentEncoding": "base64",
                 "description": "Grid cell data, interpreted using `fields`, in row-major (y-major) order"},
    },
}

_LINE_TYPE = _enum("foxglove.LineType", "Drawing primitive to use for lines", ["LINE_STRIP", "LINE_LOOP", "LINE_LIST"])

SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": SCENE_UPDATE,
    "description": "An update to the entities displayed in a 3D scene",
    "$comment": "Generated by https://github.com/foxglove/schemas (trimmed copy)",
    "type": "object",
    "properties": {
        "deletions": _array(_obj("foxglove.SceneEntityDeletion", "Command to remove previously published entities", {
            "timestamp": _time("Timestamp of the deletion. Only matching entities earlier than this timestamp will "
                               "be deleted."),
            "type": _enum("foxglove.SceneEntityDeletionType", "Type of deletion action to perform",
                          ["MATCHING_ID", "ALL"]),
            "id": {"type": "string", "description": "Identifier which must match if `type` is `MATCHING_ID`."},
        }), "Scene entities to delete"),
        "entities": _array(_obj("foxglove.SceneEntity", "A visual element in a 3D scene. An entity may be composed "
                                "of multiple primitives which all share the same frame of reference.", {
            "timestamp": _time("Timestamp of the entity"),
            "frame_id": {"type": "string", "description": "Frame of reference"},
            "id": {"type": "string", "description": "Identifier for the entity. A entity will replace any prior "
                                                    "entity on the same topic with the same `id`."},
            "lifetime": _time("Length of time (relative to `timestamp`) after which the entity should be "
                              "automatically removed. Zero value indicates the entity should remain visible until "
                              "it is replaced or deleted.", duration=True),
            "frame_locked": {"type": "boolean", "description": "Whether the entity should keep its location in the "
                             "fixed frame (false) or follow the frame specified in `frame_id` (true)"},
            "metadata": _array(_obj("foxglove.KeyValuePair", "A key with its associated value", {
                "key": {"type": "string", "description": "Key"},
                "value": {"type": "string", "description": "Value"},
            }), "Additional user-provided metadata associated with the entity. Keys must be unique."),
            "arrows": _array(_obj("foxglove.ArrowPrimitive", "A primitive representing an arrow", {
                "pose": _pose("Position of the arrow's tail and orientation of the arrow"),
                "shaft_length": _num("Length of the arrow shaft"),
                "shaft_diameter": _num("Diameter of the arrow shaft"),
                "head_length": _num("Length of the arrow head"),
                "head_diameter": _num("Diameter of the arrow head"),
                "color": _color("Color of the arrow"),
            }), "Arrow primitives"),
            "cubes": _array(_obj("foxglove.CubePrimitive", "A primitive representing a cube or rectangular prism", {
                "pose": _pose("Position of the center of the cube and orientation of the cube"),
                "size": _vector3("Size of the cube along each axis"),
                "color": _color("Color of the cube"),
            }), "Cube primitives"),
            "spheres": _array(_obj("foxglove.SpherePrimitive", "A primitive representing a sphere or ellipsoid", {
                "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
                "size": _vector3("Size (diameter) of the sphere along each axis"),
                "color": _color("Color of the sphere"),
            }), "Sphere primitives"),
            "cylinders": _array(_obj("foxglove.CylinderPrimitive", "A primitive representing a cylinder, elliptic "
                                     "cylinder, or truncated cone", {
                "pose": _pose("Position of the center of the cylinder and orientation of the cylinder"),
                "size": _vector3("Size of the cylinder's bounding box"),
                "bottom_scale": _num("0-1, ratio of the diameter of the cylinder's bottom face (min z) to the bottom "
                                     "of the bounding box"),
                "top_scale": _num("0-1, ratio of the diameter of the cylinder's top face (max z) to the top of the "
                                  "bounding box"),
                "color": _color("Color of the cylinder"),
            }), "Cylinder primitives"),
            "lines": _array(_obj("foxglove.LinePrimitive", "A primitive representing a series of points connected by "
                                 "lines", {
                "type": _LINE_TYPE,
                "pose": _pose("Origin of lines relative to reference frame"),
                "thickness": _num("Line thickness"),
                "scale_invariant": {"type": "boolean", "description": "Indicates whether `thickness` is a fixed size "
                                    "in screen pixels (true), or specified in world coordinates (false)"},
                "points": _array(_point3(), "Points along the line"),
                "color": _color("Solid color to use for the whole line. One of `color` or `colors` must be provided."),
                "colors": _array(_color("A color in RGBA format"), "Per-point colors (if specified, must have the "
                                 "same length as `points`). One of `color` or `colors` must be provided."),
                "indices": _indices(),
            }), "Line primitives"),
            "triangles": _array(_obj("foxglove.TriangleListPrimitive", "A primitive representing a set of triangles "
                                     "or a surface tiled by triangles", {
                "pose": _pose("Origin of triangles relative to reference frame"),
                "points": _array(_point3(), "Vertices to use for triangles, interpreted as a list of triples"),
                "color": _color("Solid color to use for the whole shape. One of `color` or `colors` must be "
                                "provided."),
                "colors": _array(_color("A color in RGBA format"), "Per-vertex colors (if specified, must have the "
                                 "same length as `points`)."),
                "indices": _indices(),
            }), "Triangle list primitives"),
            "texts": _array(_obj("foxglove.TextPrimitive", "A primitive representing a text label", {
                "pose": _pose("Position of the center of the text box and orientation of the text."),
                "billboard": {"type": "boolean", "description": "Whether the text should respect `pose.orientation` "
                              "(false) or always face the camera (true)"},
                "font_size": _num("Font size (height of one line of text)"),
                "scale_invariant": {"type": "boolean", "description": "Indicates whether `font_size` is a fixed size "
                                    "in screen pixels (true), or specified in world coordinates (false)"},
                "color": _color("Color of the text"),
                "text": {"type": "string", "description": "Text"},
            }), "Text primitives"),
            "models": _array(_obj("foxglove.ModelPrimitive", "A primitive representing a 3D model file loaded from "
                                  "an external URL or embedded data", {
                "pose": _pose("Origin of model relative to reference frame"),
                "scale": _vector3("Scale factor to apply to the model along each axis"),
                "color": _color("Solid color to use for the whole model if `override_color` is true."),
                "override_color": {"type": "boolean", "description": "Whether to use the color specified in `color` "
                                   "instead of any materials embedded in the original model."},
                "url": {"type": "string", "description": "URL pointing to model file."},
                "media_type": {"type": "string", "description": "Media type of embedded model"},
                "data": {"type": "string", "contentEncoding": "base64", "description": "Embedded model."},
            }), "Model primitives"),
        }), "Scene entities to add or replace"),
    },
}

LOG_SCHEMA: dict[str, Any] = {
    "title": LOG,
    "description": "A log message",
    "$comment": "Generated by https://github.com/foxglove/schemas (trimmed copy)",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of log message"),
        "level": _enum("foxglove.LogLevel", "Log level", ["UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"]),
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
    },
}

SCHEMAS: dict[str, dict[str, Any]] = {GRID: GRID_SCHEMA, SCENE_UPDATE: SCENE_UPDATE_SCHEMA, LOG: LOG_SCHEMA}

# ------------------------------------------------------------------------------ message builders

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


def stamp(ns: int) -> dict[str, int]:
    ns = max(int(ns), 0)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def cell_xy(cell: tuple[int, int] | list[int], height: int) -> tuple[float, float]:
    """Centre of cell (row, col) in the ``map`` frame: x = col + 0.5, y = (H - 1 - row) + 0.5."""
    return float(cell[1]) + 0.5, float(height - 1 - int(cell[0])) + 0.5


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _pose_at(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> dict:
    return {"position": _vec(x, y, z), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _rgba(rgb: tuple[float, float, float], a: float = 1.0) -> dict[str, float]:
    return {"r": float(rgb[0]), "g": float(rgb[1]), "b": float(rgb[2]), "a": float(a)}


def robot_color(robot: int) -> tuple[float, float, float]:
    return PALETTE[robot % len(PALETTE)]


def grid_message(ts: int, fields: list[tuple[str, int, np.dtype]], columns: list[np.ndarray], z: float) -> dict:
    """One foxglove.Grid from HxW arrays in map orientation (row 0 at the top).

    ``fields`` are (name, NumericType, numpy dtype); the arrays are packed cell by cell in that
    order (little-endian), rows flipped so grid data row j is map row H - 1 - j.
    """
    h, w = columns[0].shape
    dtype = np.dtype([(name, np.dtype(dt).newbyteorder("<")) for name, _, dt in fields])
    packed = np.empty((h, w), dtype)
    for (name, _, _), a in zip(fields, columns):
        packed[name] = np.flipud(a)
    return {
        "timestamp": stamp(ts),
        "frame_id": FRAME,
        "pose": _pose_at(0.0, 0.0, z),
        "column_count": int(w),
        "cell_size": {"x": 1.0, "y": 1.0},
        "row_stride": int(w * dtype.itemsize),
        "cell_stride": int(dtype.itemsize),
        "fields": [{"name": name, "offset": int(dtype.fields[name][1]), "type": int(t)} for name, t, _ in fields],
        "data": base64.b64encode(packed.tobytes()).decode("ascii"),
    }


def map_grid(ts: int, obstacles: np.ndarray) -> dict:
    obs = np.asarray(obstacles, bool)
    shade = np.where(obs, 40, 0).astype(np.uint8)
    alpha = np.where(obs, 255, 0).astype(np.uint8)
    return grid_message(ts, [("obstacle", UINT8, np.uint8), ("red", UINT8, np.uint8), ("green", UINT8, np.uint8),
                             ("blue", UINT8, np.uint8), ("alpha", UINT8, np.uint8)],
                        [obs.astype(np.uint8), shade, shade, shade, alpha], MAP_Z)


def activity_grid(ts: int, q: np.ndarray, z: float) -> dict:
    return grid_message(ts, [("activity", FLOAT32, np.float32)], [np.asarray(q, np.float32)], z)


def coverage_grid(ts: int, searched: np.ndarray) -> dict:
    return grid_message(ts, [("searched", UINT8, np.uint8)], [np.asarray(searched, np.uint8)], COVERAGE_Z)


def log_message(ts: int, level: int, message: str, name: str) -> dict:
    return {"timestamp": stamp(ts), "level": int(level), "message": message, "name": name, "file": "", "line": 0}


def _entity(ts: int, eid: str, metadata: dict[str, str] | None = None, **primitives: list) -> dict:
    e: dict[str, Any] = {
        "timestamp": stamp(ts), "frame_id": FRAME, "id": eid, "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": k, "value": str(v)} for k, v in (metadata or {}).items()],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[kind] = primitives.get(kind, [])
    return e


def _line(points: list[tuple[float, float]], z: float, rgb: tuple[float, float, float], alpha: float,
          thickness: float) -> dict:
    return {"type": LINE_STRIP, "pose": _pose_at(), "thickness": float(thickness), "scale_invariant": False,
            "points": [_vec(x, y, z) for x, y in points], "color": _rgba(rgb, alpha), "colors": [], "indices": []}


def robot_entity(ts: int, robot: int, cell: tuple[int, int], height: int, step: int) -> dict:
    x, y = cell_xy(cell, height)
    rgb = robot_color(robot)
    sphere = {"pose": _pose_at(x, y, ROBOT_Z), "size": _vec(ROBOT_SIZE, ROBOT_SIZE, ROBOT_SIZE), "color": _rgba(rgb)}
    text = {"pose": _pose_at(x, y, ROBOT_Z + ROBOT_SIZE), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": _rgba((1.0, 1.0, 1.0)), "text": str(robot)}
    return _entity(ts, f"robot/{robot}", {"robot": str(robot), "step": str(step), "cell": f"{cell[0]},{cell[1]}"},
                   spheres=[sphere], texts=[text])


def trail_entity(ts: int, robot: int, cells: list[tuple[int, int]], height: int) -> dict:
    pts = [cell_xy(c, height) for c in cells]
    lines = [_line(pts, TRAIL_Z, robot_color(robot), 0.8, 0.08)] if len(pts) >= 2 else []
    return _entity(ts, f"trail/{robot}", {"robot": str(robot), "cells": str(len(cells))}, lines=lines)


def plan_entity(ts: int, robot: int, here: tuple[int, int], path: list[tuple[int, int]], height: int) -> dict:
    lines = []
    if path:
        pts = [cell_xy(c, height) for c in [here, *path]]
        lines = [_line(pts, PLAN_Z, robot_color(robot), 1.0, 0.16)]
    return _entity(ts, f"plan/{robot}", {"robot": str(robot), "path": json.dumps([list(c) for c in path])},
                   lines=lines)


def route_entity(ts: int, robot: int, here: tuple[int, int], viewpoints: list[tuple[int, int]], height: int,
                 made: int) -> dict:
    """A binswarm robot's viewpoints still to visit, drawn thinner than the path it plans this step."""
    lines, cubes = [], []
    rgb = robot_color(robot)
    if viewpoints:
        lines = [_line([cell_xy(c, height) for c in [here, *viewpoints]], ROUTE_Z, rgb, 0.5, 0.06)]
        cubes = [{"pose": _pose_at(*cell_xy(c, height), ROUTE_Z), "size": _vec(0.3, 0.3, 0.05),
                  "color": _rgba(rgb, 0.8)} for c in viewpoints]
    return _entity(ts, f"route/{robot}", {"robot": str(robot), "plan_step": str(made),
                                          "viewpoints": json.dumps([list(c) for c in viewpoints])},
                   lines=lines, cubes=cubes)


def targets_entity(ts: int, found: list[tuple[int, int]], height: int) -> dict:
    cubes = [{"pose": _pose_at(*cell_xy(c, height), 0.1), "size": _vec(0.35, 0.35, 0.2),
              "color": _rgba((1.0, 0.84, 0.0))} for c in found]
    return _entity(ts, "targets", {"found": str(len(found))}, cubes=cubes)


def still_sensing(cells: list[tuple[int, int]], searched: np.ndarray) -> list[tuple[int, int]]:
    """The cells whose 3x3 window holds an unsearched cell: the viewpoints a binswarm robot has not
    skipped yet (it passes over those that would sense nothing)."""
    return [c for c in cells if not searched[window_slices(searched.shape, c)].all()]


def deletion(ts: int, eid: str) -> dict:
    return {"timestamp": stamp(ts), "type": DELETE_MATCHING_ID, "id": eid}


# ------------------------------------------------------------------------------ what the recording says

@dataclass
class _Run:
    """The parts of a recording the export draws: its index, checked, and its steps 0..K (a step
    the recording lacks rebuilt: :func:`steps_across_gaps`)."""

    rec: Recording
    index: RunIndex
    obstacles: np.ndarray
    plans: dict[int, RoutePlan]                    # step made -> the binswarm plan its tokens carried
    steps: list[Logged[P.StepMsg]] = field(init=False)

    def __post_init__(self) -> None:
        self.steps = steps_across_gaps(self.index, self.obstacles.shape)

    @property
    def rebuilt(self) -> list[int]:
        """The steps the recording lacks, drawn where the robots were then."""
        return [k for k, ev in enumerate(self.steps) if ev.seq < 0]

    @property
    def height(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def last_step(self) -> int:
        return len(self.steps) - 1

    @property
    def first_time(self) -> int:
        t = self.steps[0].log_time
        return t if self.index.first_time is None else min(self.index.first_time, t)

    @property
    def last_time(self) -> int:
        t = self.steps[-1].log_time
        return t if self.index.last_time is None else max(self.index.last_time, t)

    def step_at(self, t: int) -> int | None:
        """The step running at time t (the last step message at or before t)."""
        k = None
        for i, ev in enumerate(self.steps):
            if ev.log_time <= t:
                k = i
            else:
                break
        return k

    def paths(self) -> list[np.ndarray]:
        """Each robot's cells at steps 0..K (a robot that died stops at its last alive step)."""
        n = len(self.steps[0].msg.positions)
        out = []
        for i in range(n):
            cells = []
            for ev in self.steps:
                if not ev.msg.alive[i]:
                    break
                cells.append(ev.msg.positions[i])
            out.append(np.asarray(cells, dtype=np.int64).reshape(-1, 2))
        return out

    def move(self, step: int, robot: int) -> P.MoveMsg | None:
        st = self.index.steps.get(step)
        m = None if st is None else st.moves.get(robot)
        return None if m is None else m.msg

    def vbins(self, step: int) -> list[tuple[int, np.ndarray]]:
        """(receiving robot, VBIN) of the step's tokens that carry a VBIN of the map's size."""
        h, w = self.obstacles.shape
        st = self.index.steps.get(step)
        return [(to, np.frombuffer(m.vbin_q, "<f8").reshape(h, w))
                for to, m in (st.tokens.items() if st else ())
                if m.vbin_q is not None and len(m.vbin_q) == h * w * 8]

    def found_at(self, step: int) -> set[tuple[int, int]]:
        """The targets the step's observations report."""
        st = self.index.steps.get(step)
        return {tuple(c) for o in (st.observations.values() if st else ()) for c in o.targets}


def plans_of(extras: dict[int, list[dict]], robots: int, shape: tuple[int, int], src: str) -> dict[int, RoutePlan]:
    """Step -> the binswarm plan its tokens handed on (``extras``: each step's token extras that
    carry one). Every token of a step carries the same plan; a step where none reads as a plan of
    that step is logged and left out."""
    plans = {}
    for step, found in extras.items():
        good = [p for p in (RoutePlan.in_token(e, robots, shape) for e in found) if p is not None and p.step == step]
        if good:
            plans[step] = good[0]
        else:
            log.warning("%s: the binswarm plan in the tokens of step %d is malformed: not drawn", src, step)
    return plans


def plan_extras(index: RunIndex) -> dict[int, list[dict]]:
    """Step -> the extras of its tokens that carry a binswarm plan (steps without one left out)."""
    out = {}
    for k in sorted(index.steps):
        found = [m.extra for m in index.steps[k].tokens.values() if PLAN_KEY in m.extra]
        if found:
            out[k] = found
    return out


def steps_across_gaps(index: RunIndex, shape: tuple[int, int]) -> list[Logged[P.StepMsg]]:
    """The step events of steps 0, 1, ... to the last one recorded (all of the same swarm: _load
    checks it); one the recording lacks (a gap) is rebuilt where the robots were then can be told
    (tools.recording.track_of: the step's observations, the run result), logged halfway between
    its neighbours, and ends the list where nothing can."""
    events = index.events()
    if not events:
        return []
    n = len(events[min(events)].msg.positions)
    done = index.done.msg if index.done is not None else None
    paths, _ = trusted_result(run_result(done), shape, n)
    track = track_of(events, index, n, paths, inside_of(shape))
    out: list[Logged[P.StepMsg]] = []
    for k in range(track.steps + 1):
        ev = events.get(k)
        if ev is None:
            before = out[-1].log_time if out else min(e.log_time for e in events.values())
            after = min((e.log_time for j, e in events.items() if j > k), default=before)
            ev = Logged((before + after) // 2, -1, P.StepMsg(k, track.positions[k], track.alive[k], 0.0, False, []))
        out.append(ev)
    return out


def _load(src: str | Path) -> _Run:
    rec = read_recording(src)
    try:
        grid = rec.grid()
    except ValueError as e:
        raise RecordingError(f"{src}: the recorded map is malformed: {str(e).splitlines()[0]}") from None
    if grid is None:
        raise RecordingError(f"{src}: no map attached (not a binswarm recording?)")
    obstacles = np.asarray(grid.obstacles, bool)
    index = RunIndex.of(rec)
    events = index.events()
    if not events:
        raise RecordingError(f"{src}: no step of the run was recorded (nothing to export)")
    n = len(events[min(events)].msg.positions)
    if any(len(ev.msg.positions) != n for ev in events.values()):
        raise RecordingError(f"{src}: the step messages disagree on the number of robots")
    run = _Run(rec, index, obstacles, plans_of(plan_extras(index), n, obstacles.shape, str(src)))
    if run.rebuilt:
        log.warning("%s: steps %s are missing from the recording: drawn from where the robots were then", src,
                    step_ranges(run.rebuilt))
    if run.last_step < max(events):
        log.warning("%s: nothing tells where the robots were at step %d; exporting steps 0-%d only", src,
                    run.last_step + 1, run.last_step)
    return run


def _planner_config(run: _Run) -> PlannerConfig:
    try:
        return config_from_dict(run.rec.params())
    except (ValueError, TypeError) as e:
        raise RecordingError(f"{run.rec.path}: the recorded algorithm parameters are unusable: {e}") from None


# ------------------------------------------------------------------------------ the export

@dataclass
class ExportSummary:
    src: Path
    out: Path
    run: str
    robots: int
    steps: int                      # step messages exported (steps 0 .. steps-1)
    truncated: bool
    finished: bool                  # the run's done message was recorded
    messages: dict[str, int] = field(default_factory=dict)   # topic -> messages written
    plans: int = 0                  # binswarm plans drawn (as route/<i> entities on /robots)

    @property
    def total(self) -> int:
        return sum(self.messages.values())

    def line(self) -> str:
        vbin = sum(v for k, v in self.messages.items() if k.endswith("/vbin"))
        core = ", ".join(f"{t} {self.messages.get(t, 0)}" for t in
                         (TOPIC_MAP, TOPIC_COVERAGE, TOPIC_BIN, TOPIC_ROBOTS, TOPIC_EVENTS))
        state = " (recording truncated)" if self.truncated else "" if self.finished else " (run not finished)"
        plans = f", binswarm plans {self.plans}" if self.plans else ""
        return (f"{self.out}: {self.total} Foxglove messages from {self.steps} steps of run {self.run or '?'} "
                f"({self.robots} robots): {core}, /robot*/vbin {vbin}{plans}{state}")


def _events(run: _Run) -> list[tuple[int, str, dict]]:
    """(log_time, topic, foxglove.Log) for everything worth a line in the Log panel."""
    out: list[tuple[int, str, dict]] = []

    def add(t: int, level: int, text: str, name: str) -> None:
        out.append((t, TOPIC_EVENTS, log_message(t, level, text, name)))

    meta = run.rec.meta
    h, w = run.obstacles.shape
    n = len(run.steps[0].msg.positions)
    add(run.first_time, LOG_INFO, f"run {run.rec.run or '?'}: {meta.get('algorithm', '?')}, {n} robots, "
        f"{meta.get('steps', '?')} steps on {meta.get('map', '?')} ({w}x{h}), seed {meta.get('seed', '?')}", "export")
    end_time = run.index.done.log_time if run.index.done else None
    final_seen = run.steps[-1].msg.final
    for t, key, alive in run.index.liveliness:
        role = key.rsplit("/", 1)[-1]
        if alive:
            add(t, LOG_INFO, f"{role} joined", role)
            continue
        k = run.step_at(t)
        # a robot quits on the final step event; the recorder may hear its liveliness token go
        # before that event's sample (two channels, no common order), so a departure just before
        # the final event of a finished run is the run ending too
        ended = ((end_time is not None and t >= end_time)
                 or (final_seen and t >= run.steps[-1].log_time - FINAL_SLACK_NS))
        if ended or role == "recorder":
            add(t, LOG_INFO, f"{role} left", role)
        else:
            where = "before the first step" if k is None else f"at step {k}"
            add(t, LOG_WARNING, f"{role} left {where}, before the run ended", role)
    prev_alive: list[bool] | None = None
    for k, ev in enumerate(run.steps):
        t, m = ev.log_time, ev.msg
        for rid, reason in m.refused:
            add(t, LOG_WARNING, f"step {k - 1}: the move of robot {rid} was refused ({reason})", "world")
        if prev_alive is not None:
            for i, (was, now) in enumerate(zip(prev_alive, m.alive)):
                if was and not now:
                    add(t, LOG_ERROR, f"robot {i} died at step {k}", "world")
        prev_alive = list(m.alive)
    if run.index.done is not None:
        t, d = run.index.done.log_time, run.index.done.msg
        last_cov = run.steps[-1].msg.coverage
        if d.ok:
            res = d.result
            cov = res.get("coverage") or [last_cov]
            cov_last = cov[-1] if isinstance(cov, list) and cov else last_cov
            targets = res.get("targets")
            total = len(targets) if isinstance(targets, list) else "?"
            add(t, LOG_INFO, f"run done: coverage {100 * float(cov_last):.2f} %, targets {res.get('targets_found', '?')}"
                f"/{total} found, {res.get('steps', run.last_step)} steps", "world")
        else:
            add(t, LOG_ERROR, f"run failed: {d.reason or 'no reason given'}", "world")
    if run.rebuilt:
        add(run.steps[run.rebuilt[0]].log_time, LOG_WARNING, f"steps {step_ranges(run.rebuilt)} are missing from the "
            "recording: robots drawn where they were then", "export")
    if run.rec.tail_torn:
        add(run.last_time, LOG_WARNING, f"recording truncated: exported steps 0-{run.last_step}", "export")
    elif run.index.done is None:
        add(run.last_time, LOG_WARNING, f"the recording ends without the run's result (last step {run.last_step})",
            "export")
    out.sort(key=lambda e: e[0])
    return out


def _step_stream(run: _Run) -> Iterator[tuple[int, str, dict]]:
    """(log_time, topic, message) of the map and of every step, in step order."""
    h, w = run.obstacles.shape
    paths = run.paths()
    last = run.last_step
    first = searched_after(paths, run.obstacles.shape, last)
    bins = bin_snapshots_from_paths(run.obstacles, paths, _planner_config(run), range(last + 1))
    yield run.first_time, TOPIC_MAP, map_grid(run.first_time, run.obstacles)
    found: set[tuple[int, int]] = set()
    was_alive: set[int] = set()
    plan: RoutePlan | None = None
    kinds = ("robot", "plan", "route") if run.plans else ("robot", "plan")  # the entities a robot has
    for k, ev in enumerate(run.steps):
        t, m = ev.log_time, ev.msg
        searched = (first >= 0) & (first <= k)
        yield t, TOPIC_COVERAGE, coverage_grid(t, searched)
        plan = run.plans.get(k, plan)
        yield t, TOPIC_BIN, activity_grid(t, bins[k], BIN_Z)
        for to, q in run.vbins(k):
            yield t, topic_vbin(to), activity_grid(t, q, VBIN_Z)
        found |= run.found_at(k)
        entities, deletions = [], []
        alive = {i for i, a in enumerate(m.alive) if a}
        for i in sorted(was_alive - alive):
            deletions += [deletion(t, f"{kind}/{i}") for kind in kinds]
        for i in sorted(alive):
            here = m.positions[i]
            entities.append(robot_entity(t, i, here, h, k))
            entities.append(trail_entity(t, i, [tuple(c) for c in paths[i][:k + 1].tolist()], h))
            move = run.move(k, i)
            entities.append(plan_entity(t, i, here, list(move.path) if move else [], h))
            if plan is not None:
                entities.append(route_entity(t, i, here, still_sensing(plan.route_cells(i, w), searched), h, plan.step))
        entities.append(targets_entity(t, sorted(found), h))
        was_alive = alive
        yield t, TOPIC_ROBOTS, {"deletions": deletions, "entities": entities}
        del bins[k]


def export_foxglove(src: str | Path, out: str | Path) -> ExportSummary:
    """Write the Foxglove view of recording ``src`` to ``out`` (raises RecordingError, OSError)."""
    src, out = Path(src), Path(out)
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise RecordingError(f"{out}: refusing to overwrite the recording itself")
    run = _load(src)
    events = _events(run)
    vbin_topics = sorted({to for k in range(len(run.steps)) for to, _ in run.vbins(k)})
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    counts: dict[str, int] = {}
    try:
        with open(tmp, "wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="", library=f"binswarm {__version__} export")
            schema_ids = {name: w.register_schema(name, JSONSCHEMA, json.dumps(s, indent=1).encode())
                          for name, s in SCHEMAS.items()}
            channels: dict[str, int] = {}
            for topic, schema in [(TOPIC_MAP, GRID), (TOPIC_COVERAGE, GRID), (TOPIC_BIN, GRID),
                                  (TOPIC_ROBOTS, SCENE_UPDATE), (TOPIC_EVENTS, LOG),
                                  *((topic_vbin(k), GRID) for k in vbin_topics)]:
                channels[topic] = w.register_channel(topic, JSON, schema_ids[schema])
                counts[topic] = 0
            w.add_metadata("binswarm.export", {"source": str(src), "run": run.rec.run, "frame": FRAME,
                                               "steps": str(len(run.steps)), "truncated": str(run.rec.tail_torn)})
            for t, topic, msg in heapq.merge(_step_stream(run), events, key=lambda e: e[0]):
                w.add_message(channels[topic], log_time=int(t), publish_time=int(t), sequence=counts[topic],
                              data=json.dumps(msg, separators=(",", ":")).encode())
                counts[topic] += 1
            w.finish()
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return ExportSummary(src, out, run.rec.run, len(run.steps[0].msg.positions), len(run.steps),
                         run.rec.tail_torn, run.index.done is not None, counts,
                         sum(1 for k in run.plans if k <= run.last_step))


# ------------------------------------------------------------------------------ command line

def run(args: argparse.Namespace) -> int:
    """`swarm export`: 0 on success; a one-line error on stderr and 2 for an unusable file."""
    check_output(args.foxglove, "--foxglove", (".mcap",))
    try:
        summary = export_foxglove(args.file, args.foxglove)
    except RecordingError as e:
        print(f"swarm export: error: {str(e).splitlines()[0] if str(e) else 'unreadable recording'}",
              file=sys.stderr)
        return 2
    except OSError as e:
        print(f"swarm export: error: {e.filename or args.foxglove}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(summary.line())
    return 0
