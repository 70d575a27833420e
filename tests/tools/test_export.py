"""`swarm export --foxglove`: the Foxglove MCAP of a recording, read back with the MCAP reader
and decoded with the schemas the file carries (the SDK's official foxglove.* ones)."""

from __future__ import annotations

import hashlib
import json
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from foxglove.messages import Grid, Log, SceneUpdate
from mcap.reader import make_reader

from swarm.cli import main
from swarm.core.metrics import free_coverage_curve, reachable_from
from swarm.core.route_plan import PLAN_KEY, RoutePlan
from swarm.net import protocol as P
from swarm.net import scene as S
from swarm.planners.config import config_from_dict
from swarm.sim import bin_snapshots_from_paths
from tests.conftest import Swarm
from tests.tools.foxglove.decode import decode, decode_grid
from tests.tools.test_analyse import torn_in_last_chunk
from tools import export as X
from tools.recording import Logged, RunIndex, StepIndex, read_recording

INFO, WARNING, ERROR = 2, 3, 4  # foxglove.LogLevel
UINT8, FLOAT32 = 1, 7  # foxglove.NumericType
OFFICIAL = {"foxglove.Grid": Grid, "foxglove.SceneUpdate": SceneUpdate, "foxglove.Log": Log}


def stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


# ------------------------------------------------------------------------------ fixtures and readers

@pytest.fixture(scope="module")
def exported(recorded_run, tmp_path_factory):
    src, doc = recorded_run
    out = tmp_path_factory.mktemp("export") / "foxglove.mcap"
    summary = X.export_foxglove(src, out)
    return src, doc, out, summary


def read_export(path: Path) -> tuple[dict[str, tuple[str, str, str, bytes]], dict[str, list[tuple[int, dict]]]]:
    """topic -> (schema name, schema encoding, message encoding, schema data); topic -> [(log_time, msg)]."""
    channels, messages = {}, defaultdict(list)
    with open(path, "rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=True):
            info = (schema.name, schema.encoding, channel.message_encoding, schema.data)
            channels.setdefault(channel.topic, info)
            messages[channel.topic].append((m.log_time, decode(*info, m.data)))
    return channels, dict(messages)


def out_dict(out: S.Out) -> dict:
    """A scene's message as the export writes it, decoded back."""
    if isinstance(out.msg, dict):
        return out.msg
    msg = out.msg.message() if isinstance(out.msg, S.Update) else out.msg
    schema = type(msg).get_schema()
    return decode(schema.name, "protobuf", "protobuf", schema.data, msg.encode())


def step_times(src: Path) -> dict[int, int]:
    return {k: ev.log_time for k, ev in RunIndex.of(read_recording(src)).events().items()}


def scene_states(updates: list[tuple[int, dict]], times: dict[int, int]) -> list[dict[str, dict]]:
    """What the 3D panel holds at the end of each step: every SceneUpdate of the step applied
    (an entity replaces the one of its id, a deletion removes it)."""
    ends = [times[k + 1] if k + 1 in times else 1 << 63 for k in range(len(times))]
    held: dict[str, dict] = {}
    states, k = [], 0
    for t, u in updates:
        while t >= ends[k]:
            states.append(dict(held))
            k += 1
        for d in u["deletions"]:
            held.pop(d["id"], None)
        held.update({e["id"]: e for e in u["entities"]})
    states.append(dict(held))
    return states


# ------------------------------------------------------------------------------ channels and schemas

def test_channels_carry_the_official_schemas_and_every_message_decodes(exported):
    src, doc, out, summary = exported
    channels, messages = read_export(out)
    n = len(doc["robots"])
    expected = {"/map": "foxglove.Grid", "/coverage": "foxglove.Grid", "/bin": "foxglove.Grid",
                "/robots": "foxglove.SceneUpdate", "/events": "foxglove.Log", "/stats": "binswarm.Stats"}
    vbin = {t for t in channels if t.endswith("/vbin")}
    assert vbin and vbin <= {f"/robot{k}/vbin" for k in range(n)}
    expected.update({t: "foxglove.Grid" for t in vbin})
    assert {t: c[0] for t, c in channels.items()} == expected
    for topic, (name, schema_enc, msg_enc, data) in channels.items():
        if name in OFFICIAL:  # the SDK's own schema, byte for byte: nothing hand-copied
            assert (schema_enc, msg_enc) == ("protobuf", "protobuf") and data == OFFICIAL[name].get_schema().data
        else:
            assert (schema_enc, msg_enc) == ("jsonschema", "json") and json.loads(data) == S.STATS_SCHEMA
    for _, m in messages["/stats"]:
        assert set(m) == set(S.STATS_SCHEMA["required"])
    assert summary.messages == {t: len(v) for t, v in messages.items()}
    assert summary.steps == doc["steps"] + 1 and summary.robots == n and not summary.truncated and summary.finished


def test_stats_are_the_run_s_coverage(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    obstacles = read_recording(src).grid().obstacles
    stats = [m for _, m in messages["/stats"]]
    assert [m["step"] for m in stats] == list(range(doc["steps"] + 1))
    for k, m in enumerate(stats):
        assert m["coverage"] == pytest.approx(100 * doc["coverage"][k], abs=1e-3)
        assert m["robots_alive"] == len(doc["robots"])
    paths = [r["path"] for r in doc["robots"]]  # free coverage as SPEC and `swarm analyse` define it
    curve = free_coverage_curve(paths, obstacles, doc["steps"], reachable_from(obstacles, [p[0] for p in paths]))
    assert [m["free_coverage"] for m in stats] == pytest.approx([100 * c for c in curve], abs=1e-3)
    reported = {tuple(c) for _, e in read_recording(src).envelopes() if isinstance(e.msg, P.SensedMsg)
                for o in e.msg.observations for c in o.targets}
    assert stats[-1]["targets_found"] == len(reported) <= doc["targets_found"]  # what the swarm was told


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
    raw = np.frombuffer(m["data"], np.uint8).reshape(h, w, m["cell_stride"])[:, :, 0]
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
        assert t == times[k] and m["timestamp"] == stamp(times[k])
        g = decode_grid(m, "searched")
        assert g.shape == (h, w) and set(np.unique(g)) <= {0, 1}
        counts.append(int(g.sum()))
        assert counts[-1] == round(doc["coverage"][k] * h * w), k
    assert counts == sorted(counts)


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
        assert f == {"name": "activity", "offset": 0, "type": FLOAT32}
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
    by_robot = defaultdict(list)
    for _, e in rec.envelopes():
        if isinstance(e.msg, P.TokenMsg) and e.msg.vbin_q is not None:
            by_robot[e.msg.to].append(e.msg)
    times = step_times(src)
    for k, ms in by_robot.items():
        got = messages[f"/robot{k}/vbin"]
        assert len(got) == len(ms)
        for (t, g), m in zip(got, ms):
            assert times[m.step] <= t < times.get(m.step + 1, 1 << 63)  # drawn within its step
            q = np.frombuffer(m.vbin_q, "<f8").reshape(shape).astype(np.float32)
            assert np.array_equal(decode_grid(g, "activity"), q)


# ------------------------------------------------------------------------------ robots and events

def trail_points(entities: dict[str, dict], robot: int) -> list[tuple[float, float]]:
    """A robot's trail, its pieces joined (each starts at the cell the one before ends on)."""
    pieces = sorted((int(eid.split("/")[2]), e) for eid, e in entities.items() if eid.startswith(f"trail/{robot}/"))
    pts: list[tuple[float, float]] = []
    for _, e in pieces:
        line = [(p["x"], p["y"]) for p in e["lines"][0]["points"]] if e["lines"] else []
        pts += line[1:] if pts else line
    return pts


def test_trail_pieces_join_up_and_a_step_redraws_only_the_newest():
    steps = [P.StepMsg(k, [(0, k % 2)], [True], 0.0) for k in range(S.KEYFRAME + 2)]  # a keyframe of 6 pieces
    scene = S.Scene(np.zeros((3, 3), bool), config_from_dict({}).bin)
    held: dict[str, dict] = {}
    for m in steps:
        (robots,) = [out_dict(o) for o in scene.on_step(m.step, m) if o.topic == S.TOPIC_ROBOTS]
        trails = [e["id"] for e in robots["entities"] if e["id"].startswith("trail/")]
        newest = f"trail/0/{m.step // S.TRAIL_PIECE}"
        assert trails == ([f"trail/0/{p}" for p in range(m.step // S.TRAIL_PIECE + 1)]
                          if m.step % S.KEYFRAME == 0 else [newest])
        held.update({e["id"]: e for e in robots["entities"]})
        want = [S.cell_xy(s.positions[0], 3) for s in steps[:m.step + 1]]
        assert trail_points(held, 0) == (want if m.step else [])  # one cell is no line yet


def test_scene_has_one_robot_entity_per_robot_at_its_cell(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    h = doc["map"]["height"]
    n = len(doc["robots"])
    times = step_times(src)
    states = scene_states(messages["/robots"], times)
    assert len(states) == doc["steps"] + 1
    moves = {(e.msg.step, e.msg.robot): e.msg for _, e in read_recording(src).envelopes() if isinstance(e.msg, P.MoveMsg)}
    for k in (0, 1, 15, doc["steps"]):
        ents = states[k]
        assert sorted(i for i in ents if i.startswith("robot/")) == [f"robot/{i}" for i in range(n)]
        colors = set()
        for i in range(n):
            cell = doc["robots"][i]["path"][k]
            x, y = cell[1] + 0.5, (h - 1 - cell[0]) + 0.5
            robot = ents[f"robot/{i}"]
            (sphere,) = robot["spheres"]
            pos = sphere["pose"]["position"]
            assert (pos["x"], pos["y"]) == (x, y) == S.cell_xy(cell, h)
            colors.add(tuple(sphere["color"][c] for c in "rgb"))
            assert robot["frame_id"] == "map" and robot["timestamp"] == stamp(times[k])
            assert trail_points(ents, i) == ([S.cell_xy(c, h) for c in doc["robots"][i]["path"][:k + 1]] if k else [])
            if k == doc["steps"]:  # the final step plans nothing: the last plan drawn is the step before's
                continue
            plan = ents[f"plan/{i}"]
            assert json.loads({kv["key"]: kv["value"] for kv in plan["metadata"]}["path"]) == \
                [list(c) for c in moves[(k, i)].path]
            pts = [(p["x"], p["y"]) for p in plan["lines"][0]["points"]]
            assert pts[0] == (x, y)
            assert pts[1:] == [S.cell_xy(c, h) for c in moves[(k, i)].path]
            assert pts[1] == S.cell_xy(doc["robots"][i]["path"][k + 1], h)  # the plan's first cell is taken
        assert len(colors) == n
    assert all(u["deletions"] == [] for _, u in messages["/robots"])


def test_events_log_joins_and_the_done_event(exported):
    src, doc, out, _ = exported
    _, messages = read_export(out)
    logs = [m for _, m in messages["/events"]]
    texts = [m["message"] for m in logs]
    for i in range(len(doc["robots"])):
        assert f"robot{i} joined" in texts
    (done,) = [m for m in logs if m["message"].startswith("run done")]
    assert done["level"] == INFO and done["name"] == "world"
    assert f"coverage {100 * doc['coverage'][-1]:.2f} %" in done["message"]
    assert f"targets {doc['targets_found']}/{len(doc['targets'])}" in done["message"]
    assert not [m for m in logs if m["level"] >= WARNING]  # a clean run: no warnings
    ts = [lt for lt, _ in messages["/events"]]
    assert ts == sorted(ts)


class HandMade:
    """The recording stub a hand-made run needs."""

    run, meta, truncated, tail_torn, path = "x", {}, False, False, Path("x.mcap")

    def params(self):
        return {}


def hand_made_run(steps: list[tuple[int, P.StepMsg]], alive=(), tokens=None, first_time=None,
                  last_time=None) -> X._Run:
    """A run on a 3x3 map over a hand-made index: the step events at their log times, the
    liveliness changes as (log time, role, alive) and ``tokens`` (step -> (log time, token))."""
    index = RunIndex(steps={k: StepIndex(k, event=Logged(t, k, m)) for k, (t, m) in enumerate(steps)},
                     liveliness=[(t, P.key_alive("x", role), a) for t, role, a in alive],
                     first_time=first_time, last_time=last_time)
    for k, (t, tok) in (tokens or {}).items():
        index.steps[k].add_token(t, tok)
    return X._Run(HandMade(), index, np.zeros((3, 3), bool), {})


def drawn(run: X._Run, topic: str) -> list[dict]:
    return [out_dict(o) for o in X.scene_of(run) if o.topic == topic]


def test_refusals_and_deaths_become_events_and_deletions():
    """The event and deletion logic on a hand-made run (a live run rarely refuses, never survives a death)."""
    steps = [P.StepMsg(0, [(0, 0), (2, 2)], [True, True], 0.5),
             P.StepMsg(1, [(0, 1), (2, 2)], [True, True], 0.6, refused=[(1, "occupied")]),
             P.StepMsg(2, [(0, 1), (2, 2)], [True, False], 0.6, final=True)]
    second = 10 ** 9  # log times are nanoseconds
    run = hand_made_run([(100 + k * second, m) for k, m in enumerate(steps)],
                        alive=[(50, "robot0", True), (50, "robot1", True), (101 + second, "robot1", False),
                               (100 + 2 * second - second // 10, "robot0", False)],
                        first_time=50, last_time=102 + 2 * second)
    texts = {m["message"]: m["level"] for m in drawn(run, "/events")}
    # robot 0 quit on the final event, though the recorder heard it a little before that event
    assert texts["robot0 left"] == INFO
    assert texts["step 0: the move of robot 1 was refused (occupied)"] == WARNING
    assert texts["robot 1 died at step 2"] == ERROR
    assert texts["robot1 left at step 1, before the run ended"] == WARNING
    scenes = drawn(run, "/robots")
    assert [d["id"] for d in scenes[2]["deletions"]] == ["robot/1", "plan/1"]
    assert "robot/1" not in {e["id"] for e in scenes[2]["entities"]}
    stats = drawn(run, "/stats")
    assert [s["robots_alive"] for s in stats] == [2, 2, 1]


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
    assert not any(t.endswith("/vbin") for t in channels)
    h, w = doc["map"]["height"], doc["map"]["width"]
    n = len(doc["robots"])
    plans = {}  # step made -> routes as cells, read from the recorded tokens independently of the export
    for _, e in read_recording(src).envelopes():
        if isinstance(e.msg, P.TokenMsg) and PLAN_KEY in e.msg.extra:
            sent = e.msg.extra[PLAN_KEY]
            plans[sent["step"]] = [[(v // (w + 2) - 1, v % (w + 2) - 1) for v in r] for r in sent["routes"]]
    assert summary.plans == len(plans) >= doc["steps"] // 2  # 20x20 re-plans every step
    assert f"binswarm plans {len(plans)}" in summary.line()
    searched = np.zeros((h, w), bool)
    shown = 0
    for k, ents in enumerate(scene_states(messages["/robots"], step_times(src))):
        for path in (r["path"] for r in doc["robots"]):
            r, c = path[min(k, len(path) - 1)]
            searched[max(r - 1, 0):r + 2, max(c - 1, 0):c + 2] = True
        made = max(m for m in plans if m <= k)
        for i in range(n):
            e = ents[f"route/{i}"]
            meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
            want = [c for c in plans[made][i] if not searched[max(c[0] - 1, 0):c[0] + 2, max(c[1] - 1, 0):c[1] + 2].all()]
            assert int(meta["plan_step"]) == made and json.loads(meta["viewpoints"]) == [list(c) for c in want]
            assert [(b["pose"]["position"]["x"], b["pose"]["position"]["y"]) for b in e["cubes"]] == \
                [S.cell_xy(c, h) for c in want]
            if want:
                here = doc["robots"][i]["path"][k]
                (line,) = e["lines"]
                assert [(q["x"], q["y"]) for q in line["points"]] == [S.cell_xy(c, h) for c in [here, *want]]
                shown += 1
            else:
                assert e["lines"] == []
    assert shown > doc["steps"]  # most steps draw routes with viewpoints left


def test_a_dead_binswarm_robot_loses_its_route_too():
    steps = [P.StepMsg(0, [(0, 0), (2, 2)], [True, True], 0.5),
             P.StepMsg(1, [(0, 1), (2, 2)], [True, False], 0.6, final=True)]
    stride = 3 + 2
    plan = RoutePlan(0, ((1 * stride + 3,), (3 * stride + 1,)), ((1,), (1,)))  # cells (0, 2) and (2, 0)
    token = P.TokenMsg(0, 1, [0, 1], [], [], extra={PLAN_KEY: plan.to_msg()})
    run = hand_made_run([(100 + 10 * k, m) for k, m in enumerate(steps)], tokens={0: (105, token)}, first_time=50,
                        last_time=200)
    scenes = drawn(run, "/robots")
    assert not any(e["id"].startswith("route/") for e in scenes[0]["entities"])  # step 0 begins: no plan yet
    routes = {e["id"]: e for e in scenes[1]["entities"]}  # the token of step 0 hands its plan on
    # at step 0 the robots at (0, 0) and (2, 2) have not sensed (0, 2): its viewpoint still senses something
    assert json.loads({kv["key"]: kv["value"] for kv in routes["route/0"]["metadata"]}["viewpoints"]) == [[0, 2]]
    last = scenes[-1]
    assert [d["id"] for d in last["deletions"]] == ["robot/1", "plan/1", "route/1"]
    assert "route/1" not in {e["id"] for e in last["entities"]}


def test_a_malformed_plan_is_logged_and_not_drawn(caplog):
    good = RoutePlan(3, ((7,),), ((4,),)).to_msg()
    extras = {3: [{PLAN_KEY: {"step": 3, "routes": [[99]], "eta": [[4]]}}, {PLAN_KEY: good}],
              4: [{PLAN_KEY: good}],  # a plan of step 3 in a token of step 4
              5: [{PLAN_KEY: "junk"}]}
    with caplog.at_level("WARNING"):
        plans = X.plans_of(extras, 1, (3, 3), "x.mcap")
    assert plans == {3: RoutePlan(3, ((7,),), ((4,),))}
    assert sorted(int(r.getMessage().split("step ")[1].split()[0]) for r in caplog.records) == [4, 5]


def test_plans_read_from_tokens_and_their_cells():
    plan = RoutePlan(0, ((7,),), ((1,),))
    assert RoutePlan.in_token({PLAN_KEY: plan.to_msg()}, 1, (3, 3)) == plan
    assert RoutePlan.in_token({}, 1, (3, 3)) is None
    assert RoutePlan.in_token({PLAN_KEY: {"step": 0, "routes": [[99]], "eta": [[1]]}}, 1, (3, 3)) is None
    assert RoutePlan.in_token({PLAN_KEY: "junk"}, 1, (3, 3)) is None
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
    _, messages = read_export(out)  # every message decodes
    assert len(messages["/coverage"]) == len(messages["/bin"]) == len(messages["/stats"]) == summary.steps
    h, w = doc["map"]["height"], doc["map"]["width"]
    for k, (_, m) in enumerate(messages["/coverage"]):  # what survived is still exact
        assert int(decode_grid(m, "searched").sum()) == round(doc["coverage"][k] * h * w)
    assert any(m["message"].startswith("recording truncated") and m["level"] == WARNING
               for _, m in messages["/events"])


def test_run_prints_one_summary_line(exported, tmp_path, capsys):
    src, doc, _, _ = exported
    out = tmp_path / "sub" / "view.mcap"
    assert main(["export", str(src), "--foxglove", str(out)]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 1 and str(out) in lines[0] and f"{doc['steps'] + 1} steps" in lines[0]
    assert out.exists() and not list(out.parent.glob(".*tmp"))


@pytest.mark.parametrize("content", [None, b"not an mcap file\n", b"\x89MCAP0\r\n"])
def test_missing_or_unreadable_file_is_one_line_and_exit_2(tmp_path, capsys, content):
    src = tmp_path / "rec.mcap"
    if content is not None:
        src.write_bytes(content)
    out = tmp_path / "out.mcap"
    assert main(["export", str(src), "--foxglove", str(out)]) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("swarm export: error: ") and str(src) in err[0]
    assert captured.out == "" and not out.exists() and not list(tmp_path.glob(".*tmp"))


def test_refuses_to_overwrite_its_source(recorded_run, tmp_path, capsys):
    src = tmp_path / "copy.mcap"
    shutil.copy(recorded_run[0], src)
    before = src.read_bytes()
    assert main(["export", str(src), "--foxglove", str(src)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert src.read_bytes() == before


# ------------------------------------------------------------------------------ pinned exports

DATA = Path(__file__).parent / "data"

#: what the export of each recording in tests/tools/data holds (see export_digest): pinned, so
#: that a change to the recording tools that changes what they export shows
PINNED = {
    "proposed": "46f0667de6e80194f9d8f1187613378b6a08c96de497597af6c8ff1afdc5b85d",
    "binswarm": "e55c93b457a30b351c75dfe3729ab38b6781831ee1650ece0251464fdd44ef6b",
    # all 41 steps: the 16 of the gap drawn where the run result puts the robots (before, steps 0-4);
    # not "truncated": its torn first segment is joined over, the second one ends the run whole
    "segments": "177318f945258e5b3f63bdecf25bcc9cd1060a5758e5de5e3d0b9651f8badbcf",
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
