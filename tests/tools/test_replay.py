import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader

from swarm.cli import main
from swarm.net import protocol as P
from swarm.net.recorder import McapSink, Sample
from swarm.net.transport import free_port, open_session
from tests.conftest import resigned
from tests.tools.test_analyse import torn_in_last_chunk
from tools.recording import read_recording
from tools.replay import load, verify


def test_verify_reproduces_every_decision(recorded_run, capsys):
    path, _ = recorded_run
    assert main(["replay", str(path), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "120 decisions and 90 tokens" in out and "all match" in out


def tampered_copy(src, dst, change):
    """Rewrite ``src`` with ``change(record) -> envelope dict | None`` applied to every sample; a
    changed envelope is re-signed with its sender's key (an authentic but wrong message)."""
    rec = read_recording(src)
    sink = McapSink(dst, rec.meta, rec.map_text)
    for r in rec.records:
        env = change(r)
        data = r.data
        if env is not None:
            data = resigned(Path(src), env)
        sink.write(Sample(r.topic, r.kind, data, r.publish_time, r.log_time), sequence=r.sequence)
    sink.finish()


def test_verify_catches_a_forged_move(recorded_run, tmp_path, capsys):
    path, _ = recorded_run
    done = []

    def change(r):
        if r.kind != "sample" or not r.topic.endswith("/robot/2/move") or done:
            return None
        env = P.unpack_envelope(r.data)
        if env["body"]["step"] != 7:
            return None
        body = env["body"]
        cell = body["cell"]
        body["cell"] = [cell[0], cell[1] + (1 if cell[1] < 19 else -1)]
        done.append(1)
        return env

    forged = tmp_path / "forged.mcap"
    tampered_copy(path, forged, change)
    assert done
    assert main(["replay", str(forged), "--verify"]) == 1
    assert "step 7: robot 2" in capsys.readouterr().out


def test_verify_catches_a_forged_vbin(recorded_run, tmp_path, capsys):
    path, _ = recorded_run

    def change(r):
        if r.kind != "sample" or "/token/" not in r.topic:
            return None
        env = P.unpack_envelope(r.data)
        if env["body"]["step"] != 12 or env["body"]["vbin_q"] is None:
            return None
        q = np.frombuffer(env["body"]["vbin_q"], "<f8").copy()
        q[5] = np.nextafter(q[5], 1.0)  # one ulp
        env["body"]["vbin_q"] = q.tobytes()
        return env

    forged = tmp_path / "vbin.mcap"
    tampered_copy(path, forged, change)
    assert main(["replay", str(forged), "--verify"]) == 1
    assert "vbin_q" in capsys.readouterr().out


def test_replay_republishes_on_a_fresh_bus(recorded_run, tmp_path):
    path, _ = recorded_run
    rec = read_recording(path)
    expected = sum(1 for r in rec.records if r.kind == "sample")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "swarm.cli", "replay", str(path), "--speed", "0", "--wait", "2",
                             "--listen", f"tcp/127.0.0.1:{port}"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    got: list[str] = []
    lock = threading.Lock()
    try:
        deadline = time.monotonic() + 10
        session = None
        while session is None and time.monotonic() < deadline:
            try:
                session = open_session("client", connect=[f"tcp/127.0.0.1:{port}"])
            except zenoh.ZError:
                time.sleep(0.1)
        assert session is not None

        def on(sample):
            with lock:
                got.append(str(sample.key_expr))

        sub = session.declare_subscriber(P.key_all(rec.run), on)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
        time.sleep(0.3)
        sub.undeclare()
        session.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert len(got) == expected and f"re-published {expected} samples" in out


def test_truncated_and_recovered(recorded_run, tmp_path, capsys):
    path, _ = recorded_run
    cut = torn_in_last_chunk(path, tmp_path / "cut.mcap")
    partial = read_recording(cut)
    assert partial.truncated and 0 < len(partial.records) < len(read_recording(path).records)
    assert main(["replay", str(cut), "--verify"]) == 0
    assert "truncated" in capsys.readouterr().out
    fixed = tmp_path / "fixed.mcap"
    assert main(["recover", str(cut), str(fixed)]) == 0
    with open(fixed, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == len(partial.records)
    again = read_recording(fixed)
    assert not again.truncated and [r.data for r in again.records] == [r.data for r in partial.records]
    assert again.meta == partial.meta and again.map_text == partial.map_text
    # recover and analyse call a recording by the same names
    out = capsys.readouterr().out
    assert f"{cut} was TRUNCATED (torn file); the copy is TRUNCATED (no final step)" in out
    assert main(["analyse", str(cut)]) == 0 and "TRUNCATED (torn file)" in capsys.readouterr().out
    assert main(["analyse", str(fixed)]) == 0 and "TRUNCATED (no final step)" in capsys.readouterr().out
    assert main(["recover", str(path), str(tmp_path / "again.mcap")]) == 0
    assert f"{path} was finished; the copy is finished" in capsys.readouterr().out


def test_unsigned_forgeries_are_ignored(recorded_run, tmp_path, capsys):
    """A forged move without its sender's signature is dropped like garbage: the run still verifies."""
    path, _ = recorded_run
    rec = read_recording(path)
    sink = McapSink(tmp_path / "spoofed.mcap", rec.meta, rec.map_text)
    for r in rec.records:
        sink.write(Sample(r.topic, r.kind, r.data, r.publish_time, r.log_time), sequence=r.sequence)
        if r.topic.endswith("/robot/1/move"):
            env = P.unpack_envelope(r.data)
            env.pop("sig")
            env["body"]["cell"] = [0, 0]
            sink.write(Sample(r.topic, r.kind, msgpack.packb(env, use_bin_type=True), r.publish_time, r.log_time + 1))
    sink.finish()
    assert main(["replay", str(tmp_path / "spoofed.mcap"), "--verify"]) == 0
    assert "all match" in capsys.readouterr().out


def test_bad_files_are_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    for argv in (["replay", str(tmp_path / "none.mcap"), "--verify"], ["replay", str(junk)],
                 ["recover", str(junk), str(tmp_path / "o.mcap")]):
        assert main(argv) == 2
        assert len(capsys.readouterr().err.strip().splitlines()) == 1


#: the verdicts on the recordings in tests/tools/data (a proposed run, a binswarm run, a run in
#: two segments whose recorder was killed), pinned: (decisions, tokens, skipped, first step of the
#: unverified tail)
# (decisions, tokens, gone around, unverified tail, steps not recorded whole, steps after them not
# verifiable): the segments' recording, made before the keyframes, holds no state after its gap
PINNED = {"proposed": (60, 40, [], None, [], []), "binswarm": (60, 40, [], None, [], []),
          "segments": (12, 8, [], None, list(range(4, 22)), list(range(22, 40)))}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_verdict_on_a_pinned_recording_is_unchanged(name):
    v = verify(load(Path(__file__).parent / "data" / f"{name}.mcap"))
    assert v.ok and not v.mismatches
    assert (v.decisions, v.tokens, v.skipped, v.unverified_tail, v.missing, v.unverified) == PINNED[name]


def test_a_run_stopped_inside_a_step_verifies_up_to_it(recorded_run, tmp_path, capsys):
    """A whole file whose run stopped mid-step (Ctrl-C): the whole steps verify, the half-recorded
    last one is reported, not failed."""
    path, _ = recorded_run
    rec = read_recording(path)
    step10 = next(i for i, r in enumerate(rec.records) if r.topic == P.key_step(rec.run)
                  and P.unpack_envelope(r.data)["body"]["step"] == 10)
    second_move = [i for i, r in enumerate(rec.records) if i > step10 and r.topic.endswith("/move")
                   and P.unpack_envelope(r.data)["body"]["step"] == 10][1]
    sink = McapSink(tmp_path / "stopped.mcap", rec.meta, rec.map_text)
    for r in rec.records[:second_move + 1]:  # what was recorded until the run stopped
        sink.write(Sample(r.topic, r.kind, r.data, r.publish_time, r.log_time), sequence=r.sequence)
    sink.finish()
    assert main(["replay", str(tmp_path / "stopped.mcap"), "--verify"]) == 0
    out = capsys.readouterr().out
    assert "all match" in out and "stops inside step 10" in out and "40 decisions" in out


def without_steps(rec, lost: range):
    """The recording as if every message of the steps in ``lost`` had never been recorded (a gap
    no cache filled)."""
    import dataclasses

    keep = []
    for r in rec.records:
        try:
            env = P.unpack_envelope(r.data)
        except P.ProtocolError:
            keep.append(r)
            continue
        body = env.get("body")
        step = body.get("step") if isinstance(body, dict) else None
        if not (isinstance(step, int) and step in lost):
            keep.append(r)
    assert len(keep) < len(rec.records)
    return dataclasses.replace(rec, records=keep)


def test_verify_goes_on_past_a_gap_from_the_next_recorded_state(recorded_run):
    """Steps 10-12 lost: the steps a message of which may be missing (the senders' sequences have
    holes from their last message of step 9 to their first of step 13) and those up to the world's
    next keyframe (step 25: it publishes the shared state every 25 steps of a recorded run) are
    reported; every other decision re-runs."""
    path, _ = recorded_run
    rec = without_steps(read_recording(path), range(10, 13))
    v = verify(rec)
    assert v.ok, v.mismatches[:3]
    assert v.missing == [9, 10, 11, 12, 13] and v.unverified == list(range(14, 25)) and v.stopped is None
    assert v.decisions == 4 * (9 + 5)  # steps 0-8 and 25-29


def test_verify_of_a_planner_with_a_memory_stops_at_a_gap():
    """binswarm keeps its plan in the planner memory, which no recording holds: past a gap its
    decisions cannot be re-run, and verify says so instead of failing them."""
    rec = without_steps(load(Path(__file__).parent / "data" / "binswarm.mcap"), range(8, 10))
    v = verify(rec)
    assert v.ok and not v.mismatches and v.missing and v.missing[0] == 7
    assert v.stopped is not None and "binswarm keeps a memory" in v.stopped
    assert v.decisions == 3 * 7  # steps 0-6
