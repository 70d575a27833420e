"""`swarm rogue` (started by `swarm launch --fault garbage:KEY|all@STEP`): a hostile client.

On every step event it sends, on each target key, three bad messages (rotating through the
kinds): bytes that are not msgpack, msgpack that is not an envelope, wrong schema versions,
foreign run ids, wrong kinds, wrong types, out-of-range cells, and well-formed messages that
claim to be a robot or the world but lack the run's nonce; now and then an oversized payload;
and garbage queries to the world's queryables. With ``all`` the targets include, for each robot,
the local-chain part key to its neighbour id (``robot/K/part/K+1``), which robots under
``--chains local`` subscribe to. The run's paths must not change: in a secured run the router
drops all of it (the rogue's certificate grants no key); in an --insecure one every receiver
must.
"""

from __future__ import annotations

import logging
import time

import msgpack
import numpy as np
import zenoh

from swarm.net import protocol as P
from swarm.net.credentials import Credentials
from swarm.net.transport import ConnectError, open_session

log = logging.getLogger(__name__)

PER_KEY_PER_STEP = 3
OVERSIZED_EVERY = 50  # steps: an 8 MiB payload reaches every subscriber of its key


def target_keys(run: str, key: str, robots: int) -> list[str]:
    """The keys to flood: ``key`` under the run, or for ``all`` every step, done and robot key
    (the part keys from each robot to its neighbour id, as local chains use them)."""
    if key != "all":
        return [f"{P.root(run)}/{key.strip('/')}"]
    keys = [P.key_step(run), P.key_sensed(run), P.key_done(run)]
    for i in range(robots):
        keys += [P.key_token(run, (i + 1) % robots, i), P.key_move(run, i), P.key_held_served(run, i)]
        if robots > 1:
            keys.append(P.key_part(run, i, (i + 1) % robots))
    return keys


def kind_of_key(key: str) -> str:
    """The message kind that belongs on ``key``: its last segment (``robot/K/part/J``: part,
    ``robot/K/token/J``: token)."""
    parts = key.split("/")
    return parts[-2] if len(parts) >= 2 and parts[-2] in ("part", "token") else parts[-1]


def envelope(run: str, sender: str, kind: str, body, seq: int, v: int = P.SCHEMA_VERSION) -> bytes:
    return msgpack.packb({"v": v, "kind": kind, "run": run, "sender": sender, "seq": seq, "t": time.time_ns(),
                          "body": body}, use_bin_type=True)


def spoof_for(key: str, run: str, step: int, robots: int, rng: np.random.Generator, seq: int) -> bytes:
    """A well-formed message for ``key`` that claims the key's owner as sender, unsigned."""
    parts = key.split("/")
    if len(parts) >= 4 and parts[-4] == "robot" and parts[-2] == "part" and parts[-3].isdigit() \
            and parts[-1].isdigit():
        rid, to = int(parts[-3]), int(parts[-1])
        return envelope(run, f"robot{rid}", "part", {"robot": rid, "step": step, "to": to, "cell": [0, 0],
                                                     "path": [[0, 0]], "rows": [0, 1], "cols": [0, 1],
                                                     "q": b"\0" * 8, "swept": b"\x01"}, seq)
    if parts[-2:] == ["world", "step"]:
        positions = [[int(rng.integers(0, 3)), int(rng.integers(0, 3))] for _ in range(robots)]
        return envelope(run, "world", "step", {"step": step + 1, "positions": positions, "alive": [True] * robots,
                                               "coverage": 0.5, "final": bool(rng.random() < 0.5), "refused": []}, seq)
    if parts[-2:] == ["world", "sensed"]:
        obs = [{"robot": i, "step": step, "cell": [1, 1], "window": [0, 3, 0, 3], "obstacles": [True] * 4 + [False] + [True] * 4,
                "targets": []} for i in range(robots)]
        return envelope(run, "world", "sensed", {"step": step, "observations": obs}, seq)
    if parts[-2:] == ["world", "done"]:
        return envelope(run, "world", "done", {"result": {"steps": 0}, "ok": False, "reason": "spoofed"}, seq)
    if len(parts) >= 2 and parts[-3] == "robot":
        rid = int(parts[-2])
        kind = parts[-1]
        if kind == "move":
            return envelope(run, f"robot{rid}", "move", {"robot": rid, "step": step, "cell": [0, 0], "path": [[0, 0]],
                                                         "timing": {}}, seq)
        if kind == "served":
            return envelope(run, f"robot{rid}", "held", {"robot": rid, "step": step, "stage": 1, "age_ms": 0.0,
                                                         "token": None}, seq)
    if len(parts) >= 4 and parts[-4] == "robot" and parts[-2] == "token" and parts[-3].isdigit() \
            and parts[-1].isdigit():
        return envelope(run, f"robot{int(parts[-3])}", "token",
                        {"step": step, "to": int(parts[-1]), "order": [int(parts[-1])], "decided": [],
                         "planned": [[0, 0]], "vbin_q": None, "vbin_searched": None, "extra": {}}, seq)
    return envelope(run, "robot0", "move", {"robot": 0, "step": step, "cell": [0, 0], "path": []}, seq)


def batch(key: str, run: str, step: int, robots: int, rng: np.random.Generator, seq: int) -> list[bytes]:
    """One payload of every kind of bad message for ``key``."""
    kind = kind_of_key(key)
    return [
        rng.bytes(int(rng.integers(1, 200))),  # not msgpack (or not an envelope)
        msgpack.packb([1, "two", 3.0]),
        envelope(run, "robot0", kind, {"step": step}, seq, v=99),  # wrong schema version
        envelope("someone-else", "robot0", "move", {"robot": 0, "step": step, "cell": [0, 0], "path": []}, seq),
        envelope(run, "world", "done" if kind != "done" else "step", {"nonsense": True}, seq),  # wrong kind
        envelope(run, "robot0", kind, {"robot": "zero", "step": [step], "cell": "here"}, seq),  # wrong types
        envelope(run, "robot0", "move", {"robot": 0, "step": step, "cell": [10**6, -7], "path": [[-9, 10**9]]}, seq),
        spoof_for(key, run, step, robots, rng, seq),  # forged identity, no valid signature
    ]


class Rogue:
    """The flooding client. Its own generator (not the run's draws: it must not touch them)
    picks the junk; every step event from ``from_step`` on triggers one :meth:`flood`."""

    def __init__(self, session: zenoh.Session, run: str, key: str, from_step: int = 0, seed: int = 0) -> None:
        self.session, self.run, self.key, self.from_step = session, run, key, from_step
        self.rng = np.random.default_rng([seed, 4242])
        self.sent = 0
        self.steps_seen = 0
        self.robots = 1
        self.last_step = -1
        self.pending = -1  # newest step event seen (set on zenoh's thread, read by the main loop)

    def learn_robots(self) -> bool:
        for rep in self.session.get(P.key_config(self.run), timeout=1.0):
            if rep.ok is not None:
                try:
                    body = P.unpack_envelope(rep.ok.payload.to_bytes()).get("body", {})
                    self.robots = int(body.get("robots", 1))
                    return True
                except (P.ProtocolError, TypeError, ValueError):
                    pass
        return False

    def on_step(self, sample: zenoh.Sample) -> None:
        try:
            step = P.unpack_envelope(sample.payload.to_bytes()).get("body", {}).get("step")
        except P.ProtocolError:
            return
        if isinstance(step, int) and step >= self.from_step:
            self.pending = max(self.pending, step)

    def flood(self, step: int) -> None:
        keys = target_keys(self.run, self.key, self.robots)
        for n, key in enumerate(keys):
            kinds = batch(key, self.run, step, self.robots, self.rng, self.sent)
            for j in range(PER_KEY_PER_STEP):  # rotate so that every kind hits every key within a few steps
                self.put(key, kinds[(step * PER_KEY_PER_STEP + n + j) % len(kinds)])
        if step % OVERSIZED_EVERY == 0:
            self.put(keys[int(self.rng.integers(len(keys)))], b"\x93" * (P.MAX_PAYLOAD + 1))
        for q in (P.key_state(self.run), P.key_moves_query(self.run), P.key_held(self.run, 0)):
            try:
                self.session.get(q, payload=self.rng.bytes(32), timeout=0.2)
            except zenoh.ZError:
                pass

    def put(self, key: str, payload: bytes) -> None:
        try:
            self.session.put(key, payload)
            self.sent += 1
        except zenoh.ZError:
            pass


def main(connect: list[str], run: str, key: str, from_step: int = 0, seconds: float | None = None,
         creds: Credentials | None = None, robots: int | None = None) -> int:
    """Flood until killed (or ``seconds``). With ``creds`` it holds a certificate of the run that
    admits it to the bus but grants it no key: the router drops all it puts."""
    try:
        session = open_session("client", connect=connect, creds=creds)
    except ConnectError as e:
        log.error("%s", e)
        return 1
    rogue = Rogue(session, run, key, from_step)
    try:
        if robots is not None:
            rogue.robots = robots
        while rogue.robots == 1 and not rogue.learn_robots():  # the world may not be up yet
            time.sleep(0.1)
        sub = session.declare_subscriber(P.key_step(run), rogue.on_step)
        deadline = None if seconds is None else time.monotonic() + seconds
        while deadline is None or time.monotonic() < deadline:
            step = rogue.pending
            if step > rogue.last_step:
                rogue.last_step = step
                rogue.flood(step)
            else:
                time.sleep(0.005)
        sub.undeclare()
    finally:
        log.info("rogue sent %d messages", rogue.sent)
        session.close()
    return 0
