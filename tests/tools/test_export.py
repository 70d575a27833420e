"""`swarm export --foxglove`: the exported channels, their schemas and what they draw."""

from __future__ import annotations

import argparse
import base64
import hashlib
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from swarm.cli import build_parser
from swarm.net import protocol as P
from swarm.planners.config import config_from_dict
from swarm.planners.binswarm import RoutePlan
from swarm.sim import bin_snapshots_from_paths
from tests.conftest import Swarm
from tests.tools.test_analyse import torn_in_last_chunk
from tools import export as X
from tools.recording import Logged, RunIndex, StepIndex, read_recording

try:  # not a project dependency: used only as a second opinion when it happens to be installed
    import jsonschema
except ImportError:  # pragma: no cover
    jsonschema = None

NUMPY_OF = {X.UINT8: np.uint8, X.INT8: np.int8, X.UINT16: "<u2", X.INT16: "<i2", X.UINT32: "<u4",
            X.INT32: "<i4", X.FLOAT32: "<f4", X.FLOAT64: "<f8"}

# ------------------------------------------------------------------------------ a tiny validator

_TYPES = {"object": dict, "array": list, "string": str, "boolean": bool}


def validate(value, schema: dict, where: str = "$", complete: bool = True) -> list[str]:
    """The subset of JSON Schema the foxglove schemas use (type, properties, items, oneOf/const,
    minimum/maximum, required, contentEncoding base64). With ``complete``, objects must carry
    exactly the schema's properties: no unknown (misspelt) field, none left out."""
    errs: list[str] = []
    t = schema.get("type")
    if t == "integer":
        if isinstance(value, bool) or not isinstance(value, int):
            return [f"{where}: expected an integer, got {value!r}"]
    elif t == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return [f"{where}: expected a number, got {value!r}"]
        if value != value or value in (float("inf"), float("-inf")):
            return [f"{where}: not finite"]
    elif t is not None and not isinstance(value, _TYPES[t]):
        return [f"{where}: expected {t}, got {type(value).__name__}"]
    if "minimum" in schema and value < schema["minimum"]:
        errs.append(f"{where}: {value} < minimum {schema['minimum']}")
    if "maximum" in schema and value > schema["maximum"]:
        errs.append(f"{where}: {value} > maximum {schema['maximum']}")
    if "oneOf" in schema:
        consts = [s["const"] for s in schema["oneOf"]]
        if isinstance(value, bool) or value not in consts:
            errs.append(f"{where}: {value!r} is none of {consts}")
    if schema.get("contentEncoding") == "base64":
        try:
            base64.b64decode(value, validate=True)
        except Exception:
            errs.append(f"{where}: not base64")
    if isinstance(value, dict) and "properties" in schema:
        props = schema["properties"]
        for k in schema.get("required", []):
            if k not in value:
                errs.append(f"{where}: required {k!r} missing")
        for k, v in value.items():
            if k not in props:
                errs.append(f"{where}: unknown field {k!r}")
            else:
                errs += validate(v, props[k], f"{where}.{k}", complete)
        if complete:
            errs += [f"{where}: field {k!r} left out" for k in props if k not in value]
    if isinstance(value, list) and "items" in schema:
        for i, v in enumerate(value):
            errs += validate(v, schema["items"], f"{where}[{i}]", complete)
    return errs


def test_the_tiny_validator_catches_what_it_should():
    g = X.GRID_SCHEMA
    ok = X.coverage_grid(5, np.zeros((2, 3), bool))
    assert validate(ok, g) == []
    assert any("unknown field 'cellstride'" in e for e in validate({**ok, "cellstride": 1}, g))
    assert any("left out" in e for e in validate({k: v for k, v in ok.items() if k != "row_stride"}, g))
    bad = json.loads(json.dumps(ok))
    bad["fields"][0]["type"] = 9
    bad["timestamp"]["nsec"] = 10**9
    bad["data"] = "not base64!"
    assert len(validate(bad, g)) == 3


# ------------------------------------------------------------------------------ fixtures

@pytest.fixture(scope="module")
def exported(recorded_run, tmp_path_factory):
    src, doc = recorded_run
    out = tmp_path_factory.mktemp("export") / "foxglove.mcap"
    summary = X.export_foxglove(src, out)
    return src, doc, out, summary


def read_export(path: Path) -> tuple[dict[str, tuple[str, str, str, dict]], dict[str, list[tuple[int, dict]]]]:
    """topic -> (schema name, schema encoding, message encoding, schema); topic -> [(log_time, msg)]."""
    channels, messages = {}, defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, m in reader.iter_messages(log_time_order=True):
            channels.setdefault(channel.topic, (schema.name, schema.encoding, channel.message_encoding,
                                                json.loads(schema.data)))
            messages[channel.topic].append((m.log_time, json.loads(m.data)))
    return channels, dict(messages)


def decode_grid(msg: dict, field: str) -> np.ndarray:
    """A Grid field as an HxW array in map orientation (row 0 at the top)."""
    data = base64.b64decode(msg["data"])
    w, stride, cell = msg["column_count"], msg["row_stride"], msg["cell_stride"]
    assert stride == w * cell and len(data) % stride == 0
    h = len(data) // stride
    (f,) = [f for f in msg["fields"] if f["name"] == field]
    dt = np.dtype(NUMPY_OF[f["type"]])
    raw = np.frombuffer(data, np.uint8).reshape(h, w, cell)[:, :, f["offset"]:f["offset"] + dt.itemsize]
    return np.flipud(np.ascontiguousarray(raw).view(dt).reshape(h, w))


def step_times(src: Path) -> dict[int, int]:
    out = {}
    for r, env in read_recording(src).envelopes():
        if isinstance(env.msg, P.StepMsg):
            out.setdefault(env.msg.step, r.log_time)
    return out


# ------------------------------------------------------------------------------ channels and schemas

def test_channels_schemas_and_every_message_validate(exported):
    src, doc, out, summary = exported
    channels, messages = read_export(out)
    n = len(doc["robots"])
    expected = {"/map": X.GRID, "/coverage": X.GRID, "/bin": X.GRID, "/robots": X.SCENE_UPDATE, "/events": X.LOG}
    for topic, name in expected.items():
        assert topic in channels, topic
    vbin = {t for t in channels if t.endswith("/vbin")}
    assert vbin and vbin <= {f"/robot{k}/vbin" for k in range(n)}
    expected.update({t: X.GRID for t in vbin})
    assert set(channels) == set(expected)
    for topic, (name, schema_enc, msg_enc, schema) in channels.items():
        assert (name, schema_enc, msg_enc) == (expected[topic], "jsonschema", "json"), topic
        assert schema["title"] == name and schema["type"] == "object"
        if jsonschema is not None:
            jsonschema.Draft202012Validator.check_schema(schema)
        for _, msg in messages[topic]:
            errs = validate(msg, schema)
            assert not errs, f"{topic}: {errs[:5]}"
            if jsonschema is not None:
                jsonschema.validate(msg, schema)
    assert summary.messages == {t: len(v) for t, v in messages.items()}
    assert summary.steps == doc["steps"] + 1 and summary.robots == n and not summary.truncated and summary.finished


def test_foxglove_enum_values_are_the_upstream_ones():
    # foxglove/schemas: NumericType UINT8=1 ... FLOAT32=7, FLOAT64=8; LogLevel INFO=2, WARNING=3, ERROR=4
    numeric = X.GRID_SCHEMA["properties"]["fields"]["items"]["properties"]["type"]["oneOf"]
    assert {o["title"]: o["const"] for o in numeric} == {"UNKNOWN": 0, "UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4,
                                                         "UINT32": 5, "INT32": 6, "FLOAT32": 7, "FLOAT64": 8}
    level = X.LOG_SCHEMA["properties"]["level"]["oneOf"]
    assert {o["title"]: o["const"] for o in level} == {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4,
                                                       "FATAL": 5}
    entity = X.SCENE_UPDATE_SCHEMA["properties"]["entities"]["items"]["properties"]
    assert set(entity) == {"timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "arrows", "cubes",
                           "spheres", "cylinders", "lines", "triangles", "texts", "models"}


# ------------------------------------------------------------------------------ grids

def test_map_grid_is_the_recorded_map_not_mirrored(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    obstacles = read_recording(src).grid().obstacles
    h, w = obstacles.shape
    [(t, m)] = messages["/map"]
    assert m["frame_id"] == "map" and m["cell_size"] == {"x": 1.0, "y": 1.0} and m["column_count"] == w
    assert m["pose"]["position"]["x"] == 0 and m["pose"]["position"]["y"] == 0
    grid = decode_grid(m, "obstacle")
    assert grid.shape == (h, w)
    assert np.array_equal(grid.astype(bool), obstacles)
    # the raw data: row j of the Grid (y from j to j+1) is map row H-1-j
    raw = np.frombuffer(base64.b64decode(m["data"]), np.uint8).reshape(h, w, m["cell_stride"])[:, :, 0]
    assert np.array_equal(raw.astype(bool), obstacles[::-1])
    assert np.array_equal(decode_grid(m, "alpha") > 0, obstacles)
    # the map comes first
    assert t <= min(lt for v in messages.values() for lt, _ in v)


def test_coverage_grid_per_step_matches_the_run(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    h, w = doc["map"]["height"], doc["map"]["width"]
    cov = messages["/coverage"]
    assert len(cov) == doc["steps"] + 1
    times = step_times(src)
    counts = []
    for k, (t, m) in enumerate(cov):
        assert t == times[k] and m["timestamp"] == X.stamp(times[k])
        g = decode_grid(m, "searched")
        assert g.shape == (h, w) and set(np.unique(g)) <= {0, 1}
        counts.append(int(g.sum()))
        assert counts[-1] == round(doc["coverage"][k] * h * w), k
    assert counts == sorted(counts)
    assert counts[-1] == round(doc["coverage"][-1] * h * w)


def test_bin_grid_is_the_bin_recomputed_from_the_paths(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    rec = read_recording(src)
    config = config_from_dict(rec.params())
    paths = [np.asarray(r["path"]) for r in doc["robots"]]
    steps = doc["steps"]
    want = bin_snapshots_from_paths(rec.grid().obstacles, paths, config, [0, 10, steps])
    bins = messages["/bin"]
    assert len(bins) == steps + 1
    for k in (0, 10, steps):
        (f,) = bins[k][1]["fields"]
        assert f == {"name": "activity", "offset": 0, "type": X.FLOAT32}
        q = decode_grid(bins[k][1], "activity")
        assert q.dtype == np.float32 and q.shape == want[k].shape
        assert np.array_equal(q, want[k].astype(np.float32))
        assert q.min() >= -config.bin.D - 1e-6 and q.max() <= config.bin.B + 1e-6
    assert not np.array_equal(decode_grid(bins[0][1], "activity"), decode_grid(bins[-1][1], "activity"))


def test_vbin_grids_are_the_tokens(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    rec = read_recording(src)
    shape = rec.grid().obstacles.shape
    tokens = [(r, e.msg) for r, e in rec.envelopes() if isinstance(e.msg, P.TokenMsg) and e.msg.vbin_q is not None]
    by_robot = defaultdict(list)
    for _, m in tokens:
        by_robot[m.to].append(m)
    times = step_times(src)
    for k, ms in by_robot.items():
        got = messages[f"/robot{k}/vbin"]
        assert len(got) == len(ms)
        for (t, g), m in zip(got, ms):
            assert t == times[m.step]
            q = np.frombuffer(m.vbin_q, "<f8").reshape(shape).astype(np.float32)
            assert np.array_equal(decode_grid(g, "activity"), q)


# ------------------------------------------------------------------------------ robots and events

def test_scene_has_one_robot_entity_per_robot_at_its_cell(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    h = doc["map"]["height"]
    n = len(doc["robots"])
    scenes = messages["/robots"]
    assert len(scenes) == doc["steps"] + 1
    moves = {(e.msg.step, e.msg.robot): e.msg for _, e in read_recording(src).envelopes() if isinstance(e.msg, P.MoveMsg)}
    for k in (0, 1, 15, doc["steps"]):
        t, scene = scenes[k]
        ents = {e["id"]: e for e in scene["entities"]}
        robots = sorted(i for i in ents if i.startswith("robot/"))
        assert robots == [f"robot/{i}" for i in range(n)]
        colors = set()
        for i in range(n):
            cell = doc["robots"][i]["path"][k]
            x, y = cell[1] + 0.5, (h - 1 - cell[0]) + 0.5
            (sphere,) = ents[f"robot/{i}"]["spheres"]
            pos = sphere["pose"]["position"]
            assert (pos["x"], pos["y"]) == (x, y) == X.cell_xy(cell, h)
            colors.add(tuple(sphere["color"][c] for c in "rgb"))
            assert ents[f"robot/{i}"]["frame_id"] == "map" and ents[f"robot/{i}"]["timestamp"] == X.stamp(t)
            trail = ents[f"trail/{i}"]["lines"]
            if k == 0:
                assert trail == []
            else:
                pts = [(p["x"], p["y"]) for p in trail[0]["points"]]
                assert pts == [X.cell_xy(c, h) for c in doc["robots"][i]["path"][:k + 1]]
            plan = ents[f"plan/{i}"]["lines"]
            if k == doc["steps"]:
                assert plan == []  # the final step plans nothing
            else:
                pts = [(p["x"], p["y"]) for p in plan[0]["points"]]
                assert pts[0] == (x, y)
                assert pts[1:] == [X.cell_xy(c, h) for c in moves[(k, i)].path]
                assert pts[1] == X.cell_xy(doc["robots"][i]["path"][k + 1], h)  # the plan's first cell is taken
        assert len(colors) == n
        assert scene["deletions"] == []


def test_events_log_joins_and_the_done_event(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    logs = [m for _, m in messages["/events"]]
    texts = [m["message"] for m in logs]
    for i in range(len(doc["robots"])):
        assert f"robot{i} joined" in texts
    (done,) = [m for m in logs if m["message"].startswith("run done")]
    assert done["level"] == X.LOG_INFO and done["name"] == "world"
    assert f"coverage {100 * doc['coverage'][-1]:.2f} %" in done["message"]
    assert f"targets {doc['targets_found']}/{len(doc['targets'])}" in done["message"]
    assert not [m for m in logs if m["level"] >= X.LOG_WARNING]  # a clean run: no warnings
    ts = [lt for lt, _ in messages["/events"]]
    assert ts == sorted(ts)


def hand_made_run(rec, steps: list[tuple[int, P.StepMsg]], alive=(), plans=None, first_time=None,
                  last_time=None) -> X._Run:
    """An export of a 3x3 map over a hand-made index: the step events at their log times and the
    liveliness changes as (log time, role, alive)."""
    index = RunIndex(steps={k: StepIndex(k, event=Logged(t, k, m)) for k, (t, m) in enumerate(steps)},
                     liveliness=[(t, P.key_alive("x", role), a) for t, role, a in alive],
                     first_time=first_time, last_time=last_time)
    return X._Run(rec, index, np.zeros((3, 3), bool), plans or {})


def test_refusals_and_deaths_become_events_and_deletions():
    """The event and deletion logic on a hand-made run (a live run rarely refuses, never survives a death)."""
    steps = [P.StepMsg(0, [(0, 0), (2, 2)], [True, True], 0.5),
             P.StepMsg(1, [(0, 1), (2, 2)], [True, True], 0.6, refused=[(1, "occupied")]),
             P.StepMsg(2, [(0, 1), (2, 2)], [True, False], 0.6, final=True)]

    class Rec:
        run, meta, truncated, tail_torn, path = "x", {}, False, False, Path("x.mcap")

        def params(self):
            return {}

    second = 10 ** 9  # log times are nanoseconds
    run = hand_made_run(Rec(), [(100 + k * second, m) for k, m in enumerate(steps)],
                        alive=[(50, "robot0", True), (50, "robot1", True), (101 + second, "robot1", False),
                               (100 + 2 * second - second // 10, "robot0", False)],
                        first_time=50, last_time=102 + 2 * second)
    texts = {m["message"]: m["level"] for _, _, m in X._events(run)}
    # robot 0 quit on the final event, though the recorder heard it a little before that event
    assert texts["robot0 left"] == X.LOG_INFO
    assert texts["step 0: the move of robot 1 was refused (occupied)"] == X.LOG_WARNING
    assert texts["robot 1 died at step 2"] == X.LOG_ERROR
    assert texts["robot1 left at step 1, before the run ended"] == X.LOG_WARNING
    scenes = [m for _, topic, m in X._step_stream(run) if topic == "/robots"]
    assert [d["id"] for d in scenes[2]["deletions"]] == ["robot/1", "plan/1"]
    assert "robot/1" not in {e["id"] for e in scenes[2]["entities"]}
    assert [len(p) for p in run.paths()] == [3, 2]


# ------------------------------------------------------------------------------ binswarm: the plan's routes

@pytest.fixture(scope="module")
def binswarm_exported(tmp_path_factory):
    """A real recorded binswarm run (its tokens carry route plans, no VBIN) and its export."""
    tmp = tmp_path_factory.mktemp("binswarm")
    s = Swarm(tmp)
    try:
        src = tmp / "run.mcap"
        code, _, err, doc = s.launch("--algorithm", "binswarm", "--map", "random:20x20:seed=3", "--robots", "3",
                                     "--steps", "25", "--seed", "5", "--record", str(src))
        assert code == 0, err[-2000:]
    finally:
        assert not s.cleanup()
    out = tmp / "foxglove.mcap"
    return src, doc, out, X.export_foxglove(src, out)


def test_binswarm_routes_are_the_plans_viewpoints_still_sensing(binswarm_exported):
    src, doc, out, summary = binswarm_exported
    channels, messages = read_export(out)
    for topic, (_, _, _, schema) in channels.items():
        for _, msg in messages[topic]:
            assert not validate(msg, schema), topic
    assert not any(t.endswith("/vbin") for t in channels)
    h, w = doc["map"]["height"], doc["map"]["width"]
    n = len(doc["robots"])
    plans = {}  # step made -> routes as cells, read from the recorded tokens independently of the export
    for _, e in read_recording(src).envelopes():
        if isinstance(e.msg, P.TokenMsg) and "binswarm_plan" in e.msg.extra:
            sent = e.msg.extra["binswarm_plan"]
            plans[sent["step"]] = [[(v // (w + 2) - 1, v % (w + 2) - 1) for v in r] for r in sent["routes"]]
    assert summary.plans == len(plans) >= doc["steps"] // 2  # 20x20 re-plans every step
    assert f"binswarm plans {len(plans)}" in summary.line()
    searched = np.zeros((h, w), bool)
    drawn = 0
    for k, (_, scene) in enumerate(messages["/robots"]):
        for path in (r["path"] for r in doc["robots"]):
            r, c = path[min(k, len(path) - 1)]
            searched[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True
        made = max(m for m in plans if m <= k)
        ents = {e["id"]: e for e in scene["entities"]}
        for i in range(n):
            e = ents[f"route/{i}"]
            meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
            want = [c for c in plans[made][i] if not searched[max(c[0] - 1, 0):c[0] + 2, max(c[1] - 1, 0):c[1] + 2].all()]
            assert int(meta["plan_step"]) == made and json.loads(meta["viewpoints"]) == [list(c) for c in want]
            assert [(b["pose"]["position"]["x"], b["pose"]["position"]["y"]) for b in e["cubes"]] == \
                [X.cell_xy(c, h) for c in want]
            if want:
                here = doc["robots"][i]["path"][k]
                (line,) = e["lines"]
                assert [(q["x"], q["y"]) for q in line["points"]] == [X.cell_xy(c, h) for c in [here, *want]]
                drawn += 1
            else:
                assert e["lines"] == []
    assert drawn > doc["steps"]  # most steps draw routes with viewpoints left


def test_a_dead_binswarm_robot_loses_its_route_too():
    steps = [P.StepMsg(0, [(0, 0), (2, 2)], [True, True], 0.5),
             P.StepMsg(1, [(0, 1), (2, 2)], [True, False], 0.6, final=True)]

    class Rec:
        run, meta, truncated, tail_torn, path = "x", {}, False, False, Path("x.mcap")

        def params(self):
            return {}

    stride = 3 + 2
    plan = RoutePlan(0, ((1 * stride + 3,), (3 * stride + 1,)), ((1,), (1,)))  # cells (0, 2) and (2, 0)
    run = hand_made_run(Rec(), [(100 + k, m) for k, m in enumerate(steps)], plans={0: plan}, first_time=50,
                        last_time=200)
    scenes = [m for _, topic, m in X._step_stream(run) if topic == "/robots"]
    first = {e["id"]: e for e in scenes[0]["entities"]}
    # at step 0 the robots at (0, 0) and (2, 2) have not sensed (0, 2): its viewpoint still senses something
    assert json.loads({kv["key"]: kv["value"] for kv in first["route/0"]["metadata"]}["viewpoints"]) == [[0, 2]]
    assert [d["id"] for d in scenes[1]["deletions"]] == ["robot/1", "plan/1", "route/1"]
    assert "route/1" not in {e["id"] for e in scenes[1]["entities"]}


def test_a_malformed_plan_is_logged_and_not_drawn(caplog):
    good = RoutePlan(3, ((7,),), ((4,),)).to_msg()
    extras = {3: [{"binswarm_plan": {"step": 3, "routes": [[99]], "eta": [[4]]}}, {"binswarm_plan": good}],
              4: [{"binswarm_plan": good}],  # a plan of step 3 in a token of step 4
              5: [{"binswarm_plan": "junk"}]}
    with caplog.at_level("WARNING"):
        plans = X.plans_of(extras, 1, (3, 3), "x.mcap")
    assert plans == {3: RoutePlan(3, ((7,),), ((4,),))}
    assert sorted(int(r.getMessage().split("step ")[1].split()[0]) for r in caplog.records) == [4, 5]


def test_plans_read_from_tokens_and_their_cells():
    plan = RoutePlan(0, ((7,),), ((1,),))
    assert RoutePlan.in_token({"binswarm_plan": plan.to_msg()}, 1, (3, 3)) == plan
    assert RoutePlan.in_token({}, 1, (3, 3)) is None
    assert RoutePlan.in_token({"binswarm_plan": {"step": 0, "routes": [[99]], "eta": [[1]]}}, 1, (3, 3)) is None
    assert RoutePlan.in_token({"binswarm_plan": "junk"}, 1, (3, 3)) is None
    assert plan.route_cells(0, 3) == [(0, 1)]


# ------------------------------------------------------------------------------ truncated, missing, CLI

def test_a_truncated_recording_exports(recorded_run, tmp_path):
    src, doc = recorded_run
    cut = torn_in_last_chunk(src, tmp_path / "cut.mcap")
    rec = read_recording(cut)
    assert rec.truncated
    assert any(isinstance(e.msg, P.StepMsg) for _, e in rec.envelopes()), \
        "the recording up to its last chunk holds no step: did the recorder's chunking change?"
    out = tmp_path / "cut-foxglove.mcap"
    summary = X.export_foxglove(cut, out)
    assert summary.truncated and 1 <= summary.steps <= doc["steps"] + 1
    channels, messages = read_export(out)
    for topic, (_, _, _, schema) in channels.items():
        for _, msg in messages[topic]:
            assert not validate(msg, schema), topic
    assert len(messages["/coverage"]) == len(messages["/bin"]) == len(messages["/robots"]) == summary.steps
    h, w = doc["map"]["height"], doc["map"]["width"]
    for k, (_, m) in enumerate(messages["/coverage"]):  # what survived is still exact
        assert int(decode_grid(m, "searched").sum()) == round(doc["coverage"][k] * h * w)
    assert any(m["message"].startswith("recording truncated") and m["level"] == X.LOG_WARNING
               for _, m in messages["/events"])


def parse(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(["export", *argv])


def test_run_prints_one_summary_line(exported, tmp_path, capsys):
    src, doc, _, _ = exported
    out = tmp_path / "sub" / "view.mcap"
    assert X.run(parse([str(src), "--foxglove", str(out)])) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and f"{doc['steps'] + 1} steps" in lines[0]
    assert out.exists() and not list(out.parent.glob(".*tmp"))


@pytest.mark.parametrize("content", [None, b"not an mcap file\n", b"\x89MCAP0\r\n"])
def test_missing_or_unreadable_file_is_one_line_and_exit_2(tmp_path, capsys, content):
    src = tmp_path / "rec.mcap"
    if content is not None:
        src.write_bytes(content)
    out = tmp_path / "out.mcap"
    assert X.run(parse([str(src), "--foxglove", str(out)])) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("swarm export: error: ") and str(src) in err[0]
    assert captured.out == "" and not out.exists() and not list(tmp_path.glob(".*tmp"))


def test_refuses_to_overwrite_its_source(recorded_run, tmp_path, capsys):
    src = tmp_path / "copy.mcap"
    shutil.copy(recorded_run[0], src)
    before = src.read_bytes()
    assert X.run(parse([str(src), "--foxglove", str(src)])) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert src.read_bytes() == before


# ------------------------------------------------------------------------------ pinned exports

DATA = Path(__file__).parent / "data"

#: what the export of each recording in tests/tools/data holds (see export_digest): pinned, so
#: that a change to the recording tools that changes what they export shows
PINNED = {
    "proposed": "014a8472541d0ed7b1606aba15b005fce296ff41c5c6799abac011519d730762",
    "binswarm": "c0607e281d1172f522befa8ca35aff4c35ae4fb6e67e5c4e9e11b8c15c19434f",
    # all 41 steps: the 16 of the gap drawn where the run result puts the robots (before, steps 0-4);
    # not "truncated": its torn first segment is joined over, the second one ends the run whole
    "segments": "b36c58a192152a27f60e7b26c83cb51621d7e4d55c5989250e002335b7948cf1",
}


def export_digest(path: Path) -> str:
    """A digest of an exported file's schemas, channels, messages and metadata: what it holds,
    whatever its chunking and compression."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for sid, s in sorted(summary.schemas.items()):
            h.update(repr((sid, s.name, s.encoding, s.data)).encode())
        for cid, c in sorted(summary.channels.items()):
            h.update(repr((cid, c.topic, c.message_encoding, c.schema_id, sorted(c.metadata.items()))).encode())
        for _, ch, m in reader.iter_messages(log_time_order=False):
            h.update(repr((ch.topic, m.log_time, m.publish_time, m.sequence, m.data)).encode())
        for md in reader.iter_metadata():
            h.update(repr((md.name, sorted(md.metadata.items()))).encode())
    return h.hexdigest()


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_export_of_a_pinned_recording_is_unchanged(name, tmp_path, monkeypatch):
    monkeypatch.chdir(DATA)  # the export names its source as given
    out = tmp_path / "foxglove.mcap"
    summary = X.export_foxglove(f"{name}.mcap", out)
    assert export_digest(out) == PINNED[name], summary.line()


def test_export_goes_on_past_a_gap(recorded_run):
    """Steps 10-12 lost from the recording: the export still has every step, the robots of the
    lost ones where the run result says they were."""
    from tests.tools.test_replay import without_steps
    from tools.export import steps_across_gaps
    from tools.recording import RunIndex

    path, result = recorded_run
    rec = without_steps(read_recording(path), range(10, 13))
    steps = steps_across_gaps(RunIndex.of(rec), (20, 20))
    assert len(steps) == 31 and [ev.msg.step for ev in steps] == list(range(31))
    assert [k for k, ev in enumerate(steps) if ev.seq < 0] == [10, 11, 12]  # rebuilt
    for k in (10, 11, 12):
        assert [list(c) for c in steps[k].msg.positions] == [r["path"][k] for r in result["robots"]]
    times = [ev.log_time for ev in steps]
    assert times == sorted(times)
