"""`swarm replay --verify` on recordings of runs with local decision chains (`--chains local`):
every decision is re-run on the parts its parents sent, every part sent is compared bit for bit,
and a forged part, move or go-around fails."""

from __future__ import annotations

from pathlib import Path

import msgpack
import numpy as np
import pytest

from swarm.cli import main
from swarm.net import protocol as P
from swarm.net.recorder import McapSink, Sample
from tests.conftest import resigned
from tests.faults.test_faults import assert_legal
from tools.analyse import analyse_file
from tools.recording import RunIndex, read_recording
from tools.replay import load, verify
from world.maps import load_map

#: 8 robots on 40x40: several decide at once, some wait for others (parts with VBIN patches)
LOCAL = ["--map", "random:40x40:seed=1", "--robots", "8", "--seed", "2", "--steps", "30", "--chains", "local"]


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    """One recorded local-chain run: (mcap path, run result dict)."""
    from tests.conftest import Swarm

    s = Swarm(tmp_path_factory.mktemp("local"))
    try:
        mcap = s.tmp / "local.mcap"
        code, _, err, doc = s.launch(*LOCAL, "--record", str(mcap), "--keep-credentials", str(s.tmp / "creds"))
        assert code == 0, err[-2000:]
        yield mcap, doc
    finally:
        assert not s.cleanup()


def rewritten(src, dst, change) -> int:
    """Rewrite ``src`` with ``change(record, envelope) -> envelope | "drop" | None`` applied to
    every valid-looking sample of the run; a changed envelope is re-signed with its sender's key
    (an authentic but wrong message). Returns how many samples were changed or dropped."""
    rec = read_recording(src)
    sink = McapSink(dst, rec.meta, rec.map_text)
    changed = 0
    for r in rec.records:
        data = r.data
        env = None
        if r.kind == "sample":
            try:
                env = change(r, P.unpack_envelope(r.data))
            except P.ProtocolError:
                env = None
        if env == "drop":
            changed += 1
            continue
        if env is not None:
            data = resigned(Path(src), env)
            changed += 1
        sink.write(Sample(r.topic, r.kind, data, r.publish_time, r.log_time), sequence=r.sequence)
    sink.finish()
    return changed


def first_part(step: int, with_patch: bool = True):
    """A change that picks the first part of ``step`` (with a VBIN patch): (change, what it hit)."""
    hit: dict = {}

    def pick(r, env):
        body = env.get("body", {})
        if hit or env.get("kind") != "part" or body.get("step") != step or (with_patch and body.get("q") is None):
            return False
        hit.update(robot=body["robot"], to=body["to"])
        return True

    return pick, hit


def test_a_local_chain_recording_verifies_and_counts_its_parts(local_run, capsys):
    path, doc = local_run
    assert main(["replay", str(path), "--verify"]) == 0
    assert "240 decisions" in capsys.readouterr().out  # and "all match"
    v = verify(load(path))
    assert v.ok and v.decisions == 240 and v.tokens == 0 and not v.skipped
    index = RunIndex.of(read_recording(path))
    parts = {(k, to, sender): m for k, s in index.steps.items() for (to, sender), m in s.parts.items()}
    assert v.parts == len(parts) == index.kinds["part"] > 0  # every part sent was compared
    assert all(m.step == k and m.to == to and m.robot == sender for (k, to, sender), m in parts.items())
    assert any(m.q is not None for m in parts.values())  # proposed's parts carry VBIN patches
    assert not index.kinds["token"]
    assert analyse_file(path).doc["message_kinds"]["part"] == len(parts)


def test_a_forged_part_fails(local_run, tmp_path, capsys):
    path, _ = local_run
    pick, hit = first_part(6)

    def change(r, env):
        if not pick(r, env):
            return None
        q = np.frombuffer(env["body"]["q"], "<f8").copy()
        q[len(q) // 2] = np.nextafter(q[len(q) // 2], 1.0)  # one ulp
        env["body"]["q"] = q.tobytes()
        return env

    forged = tmp_path / "part.mcap"
    assert rewritten(path, forged, change) == 1
    assert main(["replay", str(forged), "--verify"]) == 1
    out = capsys.readouterr().out
    assert f"step 6: the part robot {hit['robot']} sent to robot {hit['to']} differs in q" in out


def test_a_forged_move_fails(local_run, tmp_path, capsys):
    path, _ = local_run
    done = []

    def change(r, env):
        if done or not r.topic.endswith("/robot/2/move") or env["body"]["step"] != 7:
            return None
        cell = env["body"]["cell"]
        env["body"]["cell"] = [cell[0], cell[1] + (1 if cell[1] < 39 else -1)]
        done.append(1)
        return env

    forged = tmp_path / "move.mcap"
    assert rewritten(path, forged, change) == 1
    assert main(["replay", str(forged), "--verify"]) == 1
    assert "step 7: robot 2 recorded" in capsys.readouterr().out


def test_a_missing_part_or_a_false_go_around_fails(local_run, tmp_path, capsys):
    path, _ = local_run
    pick, hit = first_part(9, with_patch=False)

    def never_sent(r, env):  # the part is not sent at all: its sender's later messages count on without it
        if not hit:
            return "drop" if pick(r, env) else None
        if env.get("sender") == f"robot{hit['robot']}":
            env["seq"] -= 1
            return env
        return None

    lost = tmp_path / "lost.mcap"
    assert rewritten(path, lost, never_sent) > 1
    assert main(["replay", str(lost), "--verify"]) == 1
    assert f"step 9: no part recorded from robot(s) [{hit['robot']}] for robot {hit['to']}" in capsys.readouterr().out
    gap = tmp_path / "gap.mcap"  # a part sent but not recorded (a hole in its sender's sequence): a gap, not a fault
    pick, hit = first_part(9, with_patch=False)
    assert rewritten(path, gap, lambda r, env: "drop" if pick(r, env) else None) == 1
    assert main(["replay", str(gap), "--verify"]) == 0
    assert "not recorded whole" in capsys.readouterr().out

    def stranger(r, env):  # robot 0 claims at step 4 to have gone around a robot that is not its parent
        if not r.topic.endswith("/robot/0/move") or env["body"]["step"] != 4:
            return None
        env["body"]["around"] = [0]
        return env

    false = tmp_path / "around.mcap"
    assert rewritten(path, false, stranger) == 1
    assert main(["replay", str(false), "--verify"]) == 1
    assert "step 4: robot 0 went around [0], not its parents" in capsys.readouterr().out


def test_a_local_chain_run_with_a_killed_robot_verifies(swarm_runner):
    mcap = swarm_runner.tmp / "kill.mcap"
    code, _, err, doc = swarm_runner.launch(*LOCAL, "--fault", "kill:robot1@10", "--record", str(mcap), timeout=90)
    assert code == 0, err[-3000:]
    assert_legal(doc, load_map("random:40x40:seed=1").obstacles)
    assert doc["robots"][1].get("died_at") is not None
    v = verify(load(mcap))
    assert v.ok, v.mismatches[:5]
    assert v.parts > 0 and v.decisions < 240 and all(r == 1 for _, r in v.skipped)


def test_garbage_parts_are_dropped_under_local_chains(swarm_runner):
    """The rogue floods every key, the part keys too (--insecure: so that it reaches the robots,
    which must drop it): the paths are `swarm sim`'s, and it verifies."""
    mcap = swarm_runner.tmp / "garbage.mcap"
    code, _, err, doc = swarm_runner.launch(*LOCAL, "--fault", "garbage:all@1", "--record", str(mcap), "--insecure",
                                            timeout=90)
    assert code == 0, err[-3000:]
    assert doc == swarm_runner.sim(*LOCAL)
    index = RunIndex.of(read_recording(mcap))
    junk = sum(t.invalid for key, t in index.topics.items() if "/part/" in key)
    assert junk > 10  # the garbage on the part keys was there, and was refused
    v = verify(load(mcap))
    assert v.ok and v.parts > 0, v.mismatches[:5]
