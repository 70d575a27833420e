"""Attacks on a running secured `swarm launch`, by real clients: each run must equal `swarm sim`.

The attackers live in this test's process: an outsider without a certificate, and an insider
holding robot 3's certificate (the run keeps its credentials with --keep-credentials, so the test
can take them) who knows the run's nonce and tries to speak for robot 1 and the world, to end the
run with a forged result, to hold robot 1's liveliness token, and to answer the world's config
queries. A second run under the same run
id and CA gets the first run's recorded messages played back by a holder of a legitimate
certificate. Nothing of it may reach a robot, the world or the recording.
"""

from __future__ import annotations

import json
import os
import stat
import tempfile
import threading
import time
from pathlib import Path

import msgpack
import pytest

from swarm.net import protocol as P
from swarm.net.credentials import Authority, Credentials
from swarm.net.transport import ConnectError, free_port, open_session
from tests.conftest import processes_with
from tools.recording import RunIndex, read_recording

SCENARIO = ("--map", "random:20x20:seed=4", "--robots", "4", "--steps", "150", "--seed", "2")
MARK = "forged-by-test"


def wait_until(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def start_launch(runner, creds: Path, port: int, *extra: str):
    out = runner.tmp / f"{runner.run_id}-{len(runner.procs)}.json"
    p = runner.start("launch", "--run", runner.run_id, "--quiet", "--json", str(out), *SCENARIO,
                     "--listen", f"tls/127.0.0.1:{port}", "--keep-credentials", str(creds), *extra)
    return p, out


def finish(p, out: Path, timeout: float = 90.0) -> tuple[int, str, dict | None]:
    _, stderr = p.communicate(timeout=timeout)
    return p.returncode, stderr, json.loads(out.read_text()) if out.exists() else None


def key_bodies(creds: Path) -> list[bytes]:
    """The base64 lines of every private key in ``creds``: what must appear nowhere else."""
    return [line for f in creds.glob("*.key") for line in f.read_bytes().splitlines() if b"PRIVATE" not in line]


def exposed(needle: str, creds: Path) -> list[str]:
    """Command lines and environments of the run's processes that carry key material."""
    bodies, found = key_bodies(creds), []
    for pid in processes_with(needle):
        for what in ("cmdline", "environ"):
            try:
                data = Path(f"/proc/{pid}/{what}").read_bytes()
            except OSError:
                continue
            if b"PRIVATE KEY" in data or any(b in data for b in bodies):
                found.append(f"{pid} {what}")
    return found


def forged(run: str, sender: str, kind: str, body: dict, nonce: bytes, seq: int) -> bytes:
    return msgpack.packb({"v": P.SCHEMA_VERSION, "kind": kind, "run": run, "sender": sender, "seq": seq,
                          "t": time.time_ns(), "body": body, "n": nonce, "i": time.time_ns()}, use_bin_type=True)


class Insider:
    """Holds robot 3's certificate; puts what only robot 1 and the world may, while the run goes."""

    def __init__(self, endpoint: str, creds: Credentials, run: str, robots: int) -> None:
        self.session = open_session("client", connect=[endpoint], creds=creds)
        self.run, self.robots = run, robots
        self.nonce = b""
        self.stop = threading.Event()

    def learn_nonce(self) -> None:
        for rep in self.session.get(P.key_config(self.run), timeout=0.2):
            if rep.ok is not None:
                self.nonce = P.decode(rep.ok.payload.to_bytes(), self.run, None).msg.nonce

    def attack(self) -> None:
        run, n = self.run, self.robots
        tokens = [self.session.liveliness().declare_token(P.key_alive(run, "robot1")),
                  self.session.liveliness().declare_token(P.key_alive(run, "world"))]
        fake = forged(run, "world", "config", {"map_source": "random:20x20:seed=99", "height": 20, "width": 20,
                                               "robots": n, "steps": 3, "seed": 7, "algorithm": "random",
                                               "starts": [[0, i] for i in range(n)], "params": {}}, b"", 0)
        # answering the robots' questions to the world with a configuration of its own
        tokens.append(self.session.declare_queryable(P.key_config(run), lambda q: q.reply(q.key_expr, fake)))
        seq, step = 0, 0
        while not self.stop.is_set():
            if not self.nonce:
                self.learn_nonce()
            for key, sender, kind, body in [
                (P.key_move(run, 1), "robot1", "move", {"robot": 1, "step": step, "cell": [0, 0], "path": [[0, 0]],
                                                         "timing": {}}),
                (P.key_token(run, 1, 2), "robot1", "token", {"step": step, "to": 2, "order": [1, 2], "decided": [1],
                                                             "planned": [[0, 0]], "vbin_q": None,
                                                             "vbin_searched": None, "extra": {}}),
                (P.key_step(run), "world", "step", {"step": step + 1, "positions": [[0, 0]] * n, "alive": [True] * n,
                                                    "coverage": 1.0, "final": False, "refused": []}),
                (P.key_done(run), "world", "done", {"result": {"note": MARK, "coverage": [1.0]}, "ok": True}),
            ]:
                self.session.put(key, forged(run, sender, kind, body, self.nonce, seq))
                seq += 1
            step += 1
            time.sleep(0.02)
        for h in tokens:
            h.undeclare()
        self.session.close()


def test_outsiders_and_an_insider_change_nothing(swarm_runner, tmp_path):
    creds, port = tmp_path / "creds", free_port()
    mcap = tmp_path / "run.mcap"
    p, out = start_launch(swarm_runner, creds, port, "--record", str(mcap), "--deadline", "0.5")
    endpoint = f"tls/127.0.0.1:{port}"
    wait_until(lambda: (creds / "robot3.key").exists() and (creds / "world.key").exists(), 30, "the run's credentials")
    insider = Insider(endpoint, Credentials.of(creds, "robot3"), swarm_runner.run_id, 4)
    attack = threading.Thread(target=insider.attack, daemon=True)
    attack.start()
    try:
        wait_until(lambda: len(processes_with(swarm_runner.run_id)) >= 7, 30, "the run's processes")
        assert exposed(swarm_runner.run_id, creds) == []  # the keys are in files of a 0700 directory only
        # outsiders, while the run goes: plain TCP, a certificate of another CA
        with pytest.raises(ConnectError):
            open_session("client", connect=[endpoint.replace("tls/", "tcp/")], connect_timeout_ms=500)
        other = tmp_path / "other"
        ca = Authority.new()
        ca.save(other)
        ca.issue("robot1").write(other)
        with pytest.raises(ConnectError):
            open_session("client", connect=[endpoint], creds=Credentials.of(other, "robot1"), connect_timeout_ms=500)
        code, err, doc = finish(p, out)
    finally:
        insider.stop.set()
        attack.join(5)
    assert insider.nonce  # it knew the run's nonce: only the router stood in its way
    assert code == 0, err[-3000:]
    assert doc == swarm_runner.sim(*SCENARIO)
    assert MARK not in json.dumps(doc) and "died_at" not in json.dumps(doc)

    rec = read_recording(mcap)
    index = RunIndex.of(rec)
    # nothing forged reached the recorder (unsigned, they would count as invalid), nor anyone else
    assert sum(t.invalid for t in index.topics.values()) == 0 and not index.unattributed
    assert rec.provenance.signed and not rec.provenance.refused
    assert {"world", "recorder", "robot0", "robot1", "robot2", "robot3"} <= set(rec.provenance.keys)

    # no key material in any file the run wrote but the kept credentials
    for f in [mcap, out]:
        data = f.read_bytes()
        assert b"PRIVATE KEY" not in data and not any(b in data for b in key_bodies(creds))
    assert stat.S_IMODE(os.stat(creds).st_mode) == 0o700
    assert all(stat.S_IMODE(os.stat(k).st_mode) == 0o600 for k in creds.glob("*.key"))
    assert not list(Path(tempfile.gettempdir()).glob(f"binswarm-{swarm_runner.run_id}-*"))  # the run's own, removed


def test_a_run_refuses_another_runs_messages_under_the_same_id(swarm_runner, tmp_path):
    """Two runs under one run id and one CA (`--credentials`, as a multi-host setup is): run 1's
    recorded messages, put into run 2 by a holder of run 2's robot-1 certificate, are refused."""
    ca_dir = tmp_path / "ca"
    Authority.new().save(ca_dir)
    first = tmp_path / "first.mcap"
    code, _, err, doc1 = swarm_runner.launch(*SCENARIO, "--credentials", str(ca_dir), "--record", str(first))
    assert code == 0, err[-2000:]
    # the credentials it issued lived in its private temporary directory, gone with it
    assert not list(Path(tempfile.gettempdir()).glob(f"binswarm-{swarm_runner.run_id}-*"))
    recorded = [(r.topic, r.data) for r in read_recording(first).records
                if r.kind == "sample" and "/robot/1/" in r.topic]
    assert len(recorded) > 40

    creds, port = tmp_path / "creds2", free_port()
    p, out = start_launch(swarm_runner, creds, port, "--credentials", str(ca_dir), "--deadline", "0.5")
    wait_until(lambda: (creds / "robot1.key").exists(), 30, "run 2's credentials")
    time.sleep(0.5)
    session = open_session("client", connect=[f"tls/127.0.0.1:{port}"], creds=Credentials.of(creds, "robot1"))
    stop = threading.Event()

    def replay() -> None:
        while not stop.is_set():
            for topic, data in recorded:
                session.put(topic, data)
                if stop.is_set():
                    break
                time.sleep(0.002)

    t = threading.Thread(target=replay, daemon=True)
    t.start()
    try:
        code, err, doc2 = finish(p, out)
    finally:
        stop.set()
        t.join(5)
        session.close()
    assert code == 0, err[-3000:]
    assert doc2 == doc1 == swarm_runner.sim(*SCENARIO)
    assert "another run with this run id" in err  # refused, and said so
