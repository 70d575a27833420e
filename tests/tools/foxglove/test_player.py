"""`swarm replay RUN.mcap --foxglove`: a recording served with playback controls, driven by a
real WebSocket client the way the Foxglove app drives it (play, seek, speed)."""

from __future__ import annotations

import asyncio
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from swarm.net.transport import free_port
from tests.tools.foxglove.decode import decode_advertised
from tests.tools.test_export import read_export
from tools import export as X
from tools.foxglove import player
from tools.foxglove.client import ENDED, PAUSE, PLAY, Client

DATA = Path(__file__).parents[1] / "data"


@pytest.fixture
def served():
    """The pinned proposed recording served on a free port, in a thread; stopped at the end."""
    port, stop, ready = free_port(), threading.Event(), threading.Event()
    t = threading.Thread(target=player.serve, args=(DATA / "proposed.mcap", "127.0.0.1", port),
                         kwargs={"stop": stop, "on_ready": lambda *_: ready.set()}, daemon=True)
    t.start()
    assert ready.wait(30)
    yield f"ws://127.0.0.1:{port}"
    stop.set()
    t.join(10)
    assert not t.is_alive()


def test_play_to_the_end_sends_what_the_export_holds(served, tmp_path):
    async def go():
        async def start(c: Client) -> None:
            await asyncio.sleep(0.3)  # the advertisements, then our subscriptions
            await c.control(PLAY, 20.0)
        return await Client(served).run(30, until=lambda g: any(s.status == ENDED for s in g.playback),
                                        on_connect=start, linger=0.5)

    got = asyncio.run(go())
    info = got.server_info
    assert {"playbackControl", "time"} <= set(info["capabilities"])
    assert info["dataStartTime"] and info["dataEndTime"]
    X.export_foxglove(DATA / "proposed.mcap", tmp_path / "view.mcap")
    _, want = read_export(tmp_path / "view.mcap")
    topics = got.topics()
    assert {t: len(v) for t, v in got.messages.items()} == {t: len(v) for t, v in want.items()}
    for topic in want:
        decoded = [decode_advertised(topics[topic], d) for _, d in got.messages[topic]]
        assert decoded == [m for _, m in want[topic]], topic
        assert [t for t, _ in got.messages[topic]] == [t for t, _ in want[topic]], topic
    assert got.playback[0].status == 0 and got.playback[0].speed == 20.0 and got.playback[-1].status == ENDED
    assert got.times == sorted(got.times) and got.times


def test_a_seek_draws_the_map_again_and_plays_on_from_there(served, tmp_path):
    X.export_foxglove(DATA / "proposed.mcap", tmp_path / "view.mcap")
    _, want = read_export(tmp_path / "view.mcap")
    steps = [t for t, _ in want["/coverage"]]
    middle = steps[len(steps) // 2]

    async def go():
        async def start(c: Client) -> None:
            await asyncio.sleep(0.3)
            await c.control(PAUSE, 1.0, seek=middle)
            await asyncio.sleep(0.2)
            await c.control(PLAY, 50.0)
        return await Client(served).run(30, until=lambda g: any(s.status == ENDED for s in g.playback),
                                        on_connect=start, linger=0.5)

    got = asyncio.run(go())
    seek = [s for s in got.playback if s.did_seek]
    assert seek and seek[0].current_time == middle
    assert [t for t, _ in got.messages["/map"]] == [middle]  # drawn again where the seek went
    assert [t for t, _ in got.messages["/coverage"]] == [t for t in steps if t >= middle]


def test_replay_foxglove_errors_are_one_line(tmp_path):
    def run(*argv: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "swarm.cli", "replay", *argv], capture_output=True, text=True,
                              timeout=60, cwd=tmp_path)

    for argv in ([str(tmp_path / "none.mcap"), "--foxglove", f"127.0.0.1:{free_port()}"],
                 [str(DATA / "proposed.mcap"), "--foxglove", "nowhere:1"],
                 [str(DATA / "proposed.mcap"), "--foxglove", "--verify"]):
        r = run(*argv)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (argv, r.stderr)
