"""The recorder writes every bus sample unchanged; a killed recorder loses under a second."""

import json
import os
import signal
import time
from collections import Counter

from mcap.reader import make_reader

from swarm.net import protocol as P
from swarm.net.recorder import RecorderProcess, Sample
from swarm.net.recording_format import (CHANNEL_KEY, CHANNEL_KIND, KIND_LIVELINESS, KIND_SAMPLE, MESSAGE_ENCODING,
                                        SCHEMALESS, liveliness_alive, liveliness_data, segment_path)
from tests.conftest import processes_with
from tools.recording import read_recording, segment_paths
from world.maps import load_map


def test_recording_layout(recorded_run):
    path, result = recorded_run
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        for ch in summary.channels.values():
            assert ch.message_encoding == MESSAGE_ENCODING and ch.schema_id == SCHEMALESS
            assert ch.metadata[CHANNEL_KEY] == ch.topic and ch.metadata[CHANNEL_KIND] in (KIND_SAMPLE, KIND_LIVELINESS)
        seqs: dict[int, list[int]] = {}
        for _, ch, m in reader.iter_messages(log_time_order=False):
            seqs.setdefault(ch.id, []).append(m.sequence)
            assert m.publish_time > 0 and m.log_time > 0
        assert all(s == list(range(len(s))) for s in seqs.values())  # per-channel sequence
    rec = read_recording(path)
    assert not rec.truncated
    meta = rec.meta
    assert meta["algorithm"] == "proposed" and meta["seed"] == "5" and meta["robots"] == "4" and meta["steps"] == "30"
    assert meta["command"].startswith("swarm launch") and meta["version"]
    assert json.loads(meta["params"])["dmpc"]["horizon"] == 3
    assert (rec.grid().obstacles == load_map("random:20x20:seed=3").obstacles).all()


def test_every_message_is_recorded(recorded_run):
    path, result = recorded_run
    rec = read_recording(path)
    kinds = Counter(env.kind for _, env in rec.envelopes())
    assert kinds["move"] == 4 * 30 and kinds["sensed"] == 30  # every robot's observation in one message a step
    assert kinds["token"] == 3 * 30 and kinds["step"] == 31 and kinds["done"] == 1
    done = next(env.msg for _, env in rec.envelopes() if isinstance(env.msg, P.DoneMsg))
    assert done.result == result
    joined = {r.topic.rsplit("/", 1)[-1] for r, alive in rec.liveliness() if alive}
    assert {"world", "recorder", "robot0", "robot3"} <= joined


def test_killed_recorder_leaves_a_readable_file(swarm_runner):
    mcap = swarm_runner.tmp / "killed.mcap"
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--record", str(mcap),
                             "--map", "random:40x40:seed=1", "--robots", "3", "--steps", "100000")
    deadline = time.monotonic() + 30
    recorder = []
    while not recorder and time.monotonic() < deadline:
        recorder = [p for p in processes_with(swarm_runner.run_id)
                    if " record " in open(f"/proc/{p}/cmdline").read().replace("\0", " ")]
        time.sleep(0.1)
    time.sleep(2.5)
    killed_at = time.time_ns()
    os.kill(recorder[0], signal.SIGKILL)
    sup.send_signal(signal.SIGTERM)
    sup.communicate(timeout=15)
    rec = read_recording(mcap)
    assert rec.truncated
    steps = [env.msg.step for _, env in rec.envelopes() if isinstance(env.msg, P.StepMsg)]
    assert len(steps) > 10 and steps == sorted(steps)
    lost_s = (killed_at - rec.records[-1].log_time) / 1e9
    assert lost_s < 1.5, f"lost {lost_s:.2f} s of traffic"


def test_only_the_runs_own_result_ends_the_recording():
    """A rogue's garbage, or a spoof without the run's nonce, on the done key must not stop the
    recorder early."""
    run, nonce = "rec-run", b"8 bytes!"
    rec = RecorderProcess(None, run, nonce)
    key = P.key_done(run)
    sample = lambda data: Sample(key, KIND_SAMPLE, data, 1, 1)  # noqa: E731
    done = P.DoneMsg({"steps": 3})
    assert rec.is_done(sample(P.Encoder(run, "world", nonce=nonce).encode(done)))
    assert not rec.is_done(sample(P.Encoder(run, "world").encode(done)))  # no nonce: a spoof
    assert not rec.is_done(sample(P.Encoder(run, "world", nonce=b"another!").encode(done)))  # another run's
    assert not rec.is_done(sample(b"\xc1garbage"))
    assert not rec.is_done(sample(P.Encoder(run, "world", nonce=nonce).encode(P.StepMsg(0, [(0, 0)], [True], 0.0))))
    assert RecorderProcess(None, run).is_done(sample(P.Encoder(run, "world").encode(done)))  # no nonce known


def test_layout_helpers(tmp_path):
    assert liveliness_alive(liveliness_data(True)) is True and liveliness_alive(liveliness_data(False)) is False
    assert liveliness_alive(b"\xc1junk") is None and liveliness_alive(b"\x01") is None
    first = tmp_path / "run.mcap"
    assert segment_path(first, 0) == first and segment_path(first, 2) == tmp_path / "run.2.mcap"
    for k in (0, 1, 2):
        segment_path(first, k).write_bytes(b"")
    segment_path(first, 4).write_bytes(b"")  # after a hole: not part of the run
    assert segment_paths(first) == [first, tmp_path / "run.1.mcap", tmp_path / "run.2.mcap"]
