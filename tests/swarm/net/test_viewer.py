"""`swarm launch --foxglove`: a real WebSocket client (tools.foxglove.client, on `websockets`)
connects to a live run's viewer, subscribes to the map and robot channels and decodes them."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.net.transport import free_port
from tests.tools.foxglove.decode import decode_advertised, decode_grid
from tools.foxglove.client import receive
from world.maps import load_map

MAP = "random:40x40:seed=3"


def test_a_client_watches_a_live_run(swarm_runner):
    port = free_port()
    p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--no-record",
                           "--map", MAP, "--robots", "4", "--steps", "150", "--foxglove", f"127.0.0.1:{port}",
                           "--foxglove-fps", "40")  # a 4-robot step is ~10 ms: enough frames to check
    wanted = ("/map", "/robots", "/coverage", "/stats")
    got = receive(f"ws://127.0.0.1:{port}", 60, until=lambda g: len(g.messages.get("/robots", [])) >= 40,
                  topics=lambda t: t in wanted)
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err[-2000:]
    assert f"live view: ws://127.0.0.1:{port}" in err
    assert got.server_info["op"] == "serverInfo" and "binswarm" in got.server_info["name"]
    topics = got.topics()
    assert {t: topics[t].schema_name for t in ("/map", "/robots", "/coverage")} == {
        "/map": "foxglove.Grid", "/robots": "foxglove.SceneUpdate", "/coverage": "foxglove.Grid"}
    assert topics["/map"].encoding == "protobuf" and topics["/stats"].encoding == "json"
    # the map: sent at once to a client that subscribes mid-run
    (_, data), *_ = got.messages["/map"]
    grid = decode_advertised(topics["/map"], data)
    assert np.array_equal(decode_grid(grid, "obstacle").astype(bool), load_map(MAP).obstacles)
    # the robots: four spheres that move, on free cells, steps counting up
    obstacles = load_map(MAP).obstacles
    steps, cells = [], set()
    for _, data in got.messages["/robots"]:
        for e in decode_advertised(topics["/robots"], data)["entities"]:
            if e["id"].startswith("robot/"):
                meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
                r, c = map(int, meta["cell"].split(","))
                assert not obstacles[r, c]
                steps.append(int(meta["step"]))
                cells.add((e["id"], r, c))
    assert steps == sorted(steps) and len(set(steps)) >= 5
    assert len({e for e, _, _ in cells}) == 4 and len(cells) > 8
    cov = [decode_advertised(topics["/coverage"], d) for _, d in got.messages["/coverage"]]
    sums = [int(decode_grid(g, "searched").sum()) for g in cov]
    assert sums == sorted(sums) and sums[-1] > sums[0]


def test_foxglove_port_in_use_is_one_line_before_anything_starts(swarm_runner):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--no-record",
                               "--foxglove", f"127.0.0.1:{port}")
        _, err = p.communicate(timeout=60)
    assert p.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and f"cannot listen on 127.0.0.1:{port}" in lines[0], err


@pytest.mark.parametrize("value", ["localhost:8765", "127.0.0.1:0", "127.0.0.1:99999", "x"])
def test_a_bad_foxglove_address_is_one_line(swarm_runner, value):
    p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--no-record",
                           "--foxglove", value)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and "--foxglove" in err, err



def test_a_pump_s_robot_updates_go_as_one_message():
    from swarm.net.scene import TOPIC_EVENTS, TOPIC_ROBOTS, Out, Update
    from swarm.net.viewer import merged

    a, b, c = Update(["e1"], ["d1"]), Update(["e2"]), Update(["e3"])
    outs = merged([Out(TOPIC_ROBOTS, 1, a), Out(TOPIC_ROBOTS, 2, b), Out(TOPIC_EVENTS, 3, "log"),
                   Out(TOPIC_ROBOTS, 4, c)])
    assert [(o.topic, o.t) for o in outs] == [(TOPIC_ROBOTS, 2), (TOPIC_EVENTS, 3), (TOPIC_ROBOTS, 4)]
    assert outs[0].msg == Update(["e1", "e2"], ["d1"]) and outs[2].msg is c


@pytest.mark.parametrize("value, want", [("8766", ("127.0.0.1", 8766)), ("0.0.0.0:9000", ("0.0.0.0", 9000)),
                                         ("[::1]:9001", ("::1", 9001))])
def test_foxglove_addresses(value, want):
    from swarm.net.commands import foxglove_address

    assert foxglove_address(value) == want


def test_a_late_client_gets_the_map_and_the_first_line_and_the_plans_at_once(swarm_runner):
    """A client that connects mid-run: the map and the run's first line are sent again to it, and
    the moves (the robots' plans) are followed from the next pump on, not a check later."""
    import time as clock

    port = free_port()
    p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--no-files", "--no-record", "--map", MAP,
                           "--robots", "4", "--steps", "150", "--foxglove", f"127.0.0.1:{port}")
    clock.sleep(1.0)  # the run is under way (or the viewer still starting: then the client waits)
    got = receive(f"ws://127.0.0.1:{port}", 60, until=lambda g: len(g.messages.get("/robots", [])) >= 20,
                  topics=lambda t: t in ("/map", "/events", "/robots"))
    _, err = p.communicate(timeout=90)
    assert p.returncode == 0, err[-2000:]
    topics = got.topics()
    assert len(got.messages["/map"]) >= 1
    lines = [decode_advertised(topics["/events"], d)["message"] for _, d in got.messages["/events"]]
    assert any(line.startswith(f"run {swarm_runner.run_id}: proposed, 4 robots") for line in lines), lines
    updates = [decode_advertised(topics["/robots"], d) for _, d in got.messages["/robots"]]
    plans = [e for u in updates for e in u["entities"] if e["id"].startswith("plan/")]
    assert plans and {e["id"] for e in plans} == {f"plan/{i}" for i in range(4)}


def test_a_bad_frame_rate_is_one_line(swarm_runner):
    p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--no-record",
                           "--foxglove", f"127.0.0.1:{free_port()}", "--foxglove-fps", "0")
    _, err = p.communicate(timeout=60)
    assert p.returncode == 2 and len(err.strip().splitlines()) == 1 and "frame rate" in err, err
