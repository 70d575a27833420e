"""Everything on the bus: key expressions and message schemas, in one place.

Every key lives under ``binswarm/<run-id>/``. Every payload is a msgpack map, the *envelope*:

    {"v": SCHEMA_VERSION, "kind": str, "run": str, "sender": str, "seq": int, "t": int ns, "body": {...}}

``sender`` names the process ("world", "robot3", "supervisor"), ``seq`` counts that sender's
messages from 0 (recordings find gaps and duplicates with it). ``decode`` checks the envelope,
the run id, that the sender owns the key it published on, and the body's schema, types and
ranges; anything that fails raises :class:`ProtocolError`, which receivers log and drop.

Ownership of a key is only as good as the sender field, which any client on the bus can write.
So a run may have a secret (``BINSWARM_SECRET``, hex, handed to the processes through their
environment by the supervisor, never over the bus): then every envelope carries
``"mac": HMAC-SHA256(secret, msgpack(envelope without mac))[:16]`` and receivers refuse
messages without a valid one -- a rogue client cannot speak for a robot.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import re
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import msgpack
import numpy as np

SCHEMA_VERSION = 1
ROOT = "binswarm"
MAX_PAYLOAD = 8 * 1024 * 1024  # a 1000x1000 float64 VBIN is 8 MB: refuse anything larger
RUN_ID = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


class ProtocolError(ValueError):
    """A message that is malformed, foreign, or from a sender that does not own its key."""


# ------------------------------------------------------------------------------ key expressions

def root(run: str) -> str:
    return f"{ROOT}/{run}"


def key_all(run: str) -> str:
    return f"{root(run)}/**"


def key_alive(run: str, role: str) -> str:
    """Liveliness token of one process: role = 'world', 'robot3', 'supervisor', 'recorder'."""
    return f"{root(run)}/alive/{role}"


def key_alive_all(run: str) -> str:
    return f"{root(run)}/alive/*"


def key_config(run: str) -> str:
    """Queryable (world): the run's configuration, what a joining robot needs."""
    return f"{root(run)}/world/config"


def key_sense(run: str, robot: int) -> str:
    """Queryable (world): the robot's 3x3 window at the current step."""
    return f"{root(run)}/world/sense/{robot}"


def key_obs_query(run: str, robot: int | str = "*") -> str:
    """Queryable (world): robot ``robot``'s observation of the current step, for any robot that
    missed it on the bus (a frozen or slow peer)."""
    return f"{root(run)}/world/obs/{robot}"


def key_obs_served(run: str, robot: int | str = "*") -> str:
    """World -> all: an observation the world served through :func:`key_obs_query`, published
    once, so that a recording holds every observation a decision was made on (the robot's own
    never reached the bus when it died or froze before publishing it)."""
    return f"{root(run)}/world/served/obs/{robot}"


def key_state_served(run: str) -> str:
    """World -> all: the state the world served through :func:`key_state`, published once per
    step, so that a recording holds what a resynchronised robot planned on."""
    return f"{root(run)}/world/served/state"


def key_state(run: str) -> str:
    """Queryable (world): the shared map and BIN after the current step's sensing, for a robot
    that resumes, restarts or rejoins."""
    return f"{root(run)}/world/state"


def key_step(run: str) -> str:
    """World -> all: a step begins (positions after the previous move, coverage)."""
    return f"{root(run)}/world/step"


def key_done(run: str) -> str:
    """World -> all: the run result (SPEC §6 JSON)."""
    return f"{root(run)}/world/done"


def key_obs(run: str, robot: int | str = "*") -> str:
    """Robot -> all robots: its observation of one step."""
    return f"{root(run)}/robot/{robot}/obs"


def key_token(run: str, robot: int | str = "*") -> str:
    """Predecessor -> robot: the decision token (VBIN, planned paths), addressed to ``robot``."""
    return f"{root(run)}/robot/{robot}/token"


def key_move(run: str, robot: int | str = "*") -> str:
    """Robot -> world: its chosen next cell and planned path."""
    return f"{root(run)}/robot/{robot}/move"


def role_of_robot(robot: int) -> str:
    return f"robot{robot}"


def robot_of_role(role: str) -> int | None:
    m = re.fullmatch(r"robot(\d+)", role)
    return int(m.group(1)) if m else None


def owner_of_key(run: str, key: str) -> str | None:
    """Which sender may publish on ``key`` (None if no one: a key outside the protocol)."""
    prefix = root(run) + "/"
    if not key.startswith(prefix):
        return None
    parts = key[len(prefix):].split("/")
    if parts[0] == "world":
        return "world"
    if parts[0] == "robot" and len(parts) == 3 and parts[1].isdigit():
        if parts[2] == "token":
            return "*robot"  # any robot may hand the token to this one
        return role_of_robot(int(parts[1]))
    return None


# ------------------------------------------------------------------------------ validation helpers

def _int(v: Any, name: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProtocolError(f"{name}: expected an integer, got {type(v).__name__}")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ProtocolError(f"{name}: {v} out of range [{lo}, {hi}]")
    return v


def _float(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProtocolError(f"{name}: expected a number")
    if not np.isfinite(v):
        raise ProtocolError(f"{name}: not finite")
    return float(v)


def _str(v: Any, name: str, maxlen: int = 4096) -> str:
    if not isinstance(v, str) or len(v) > maxlen:
        raise ProtocolError(f"{name}: expected a string of at most {maxlen} characters")
    return v


def _list(v: Any, name: str, maxlen: int = 1_000_000) -> list:
    if not isinstance(v, list) or len(v) > maxlen:
        raise ProtocolError(f"{name}: expected a list of at most {maxlen} items")
    return v


def _dict(v: Any, name: str) -> dict:
    if not isinstance(v, dict) or not all(isinstance(k, str) for k in v):
        raise ProtocolError(f"{name}: expected a map with string keys")
    return v


def _cell(v: Any, name: str, shape: tuple[int, int] | None, slack: int = 0) -> tuple[int, int]:
    v = _list(v, name, 2)
    if len(v) != 2:
        raise ProtocolError(f"{name}: a cell is [row, col]")
    if shape is None:
        return (_int(v[0], name), _int(v[1], name))
    return (_int(v[0], name, -slack, shape[0] - 1 + slack), _int(v[1], name, -slack, shape[1] - 1 + slack))


def _cells(v: Any, name: str, shape: tuple[int, int] | None, maxlen: int = 100_000, slack: int = 0) -> list[tuple[int, int]]:
    return [_cell(c, name, shape, slack) for c in _list(v, name, maxlen)]


def _bytes(v: Any, name: str, size: int | None = None) -> bytes:
    if not isinstance(v, (bytes, bytearray)) or (size is not None and len(v) != size):
        raise ProtocolError(f"{name}: expected {size if size is not None else 'some'} bytes")
    return bytes(v)


@dataclass(frozen=True)
class Limits:
    """What a receiver knows about the run, to check ranges against."""

    shape: tuple[int, int] | None = None
    robots: int | None = None
    steps: int | None = None

    def robot(self, v: Any, name: str = "robot") -> int:
        return _int(v, name, 0, None if self.robots is None else self.robots - 1)

    def step(self, v: Any, name: str = "step") -> int:
        return _int(v, name, 0, None if self.steps is None else self.steps)


def pack_bool_grid(a: np.ndarray) -> bytes:
    return np.packbits(np.asarray(a, bool).ravel()).tobytes()


def unpack_bool_grid(b: bytes, shape: tuple[int, int]) -> np.ndarray:
    n = shape[0] * shape[1]
    if len(b) != (n + 7) // 8:
        raise ProtocolError(f"bool grid: {len(b)} bytes do not fit {shape}")
    return np.unpackbits(np.frombuffer(b, np.uint8), count=n).astype(bool).reshape(shape)


def pack_float_grid(a: np.ndarray) -> bytes:
    """float64, little-endian: exact, so a VBIN is bit-identical after a hop."""
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def unpack_float_grid(b: bytes, shape: tuple[int, int], lo: float, hi: float) -> np.ndarray:
    if len(b) != shape[0] * shape[1] * 8:
        raise ProtocolError(f"float grid: {len(b)} bytes do not fit {shape}")
    a = np.frombuffer(b, "<f8").reshape(shape).astype(float)
    if not np.isfinite(a).all() or a.min(initial=lo) < lo - 1e-9 or a.max(initial=hi) > hi + 1e-9:
        raise ProtocolError("float grid: values outside the BIN's range")
    return a


# ------------------------------------------------------------------------------ messages

@dataclass(frozen=True)
class RunConfig:
    """Served by the world: what any robot (local or remote) needs to join. No ground truth."""

    KIND: ClassVar[str] = "config"
    map_source: str
    height: int
    width: int
    robots: int
    steps: int
    seed: int
    algorithm: str
    starts: list[tuple[int, int]]
    params: dict[str, Any]  # {"bin": {...}, "dmpc": {...}, "options": {...}}
    deadline_s: float = 30.0

    def body(self) -> dict[str, Any]:
        d = asdict(self)
        d["starts"] = [list(c) for c in self.starts]
        return d

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "RunConfig":
        h = _int(b.get("height"), "height", 1, 100_000)
        w = _int(b.get("width"), "width", 1, 100_000)
        n = _int(b.get("robots"), "robots", 1, 100_000)
        starts = _cells(b.get("starts"), "starts", (h, w))
        if len(starts) != n:
            raise ProtocolError("starts: one per robot")
        return cls(_str(b.get("map_source"), "map_source"), h, w, n, _int(b.get("steps"), "steps", 0),
                   _int(b.get("seed"), "seed", 0), _str(b.get("algorithm"), "algorithm", 64), starts,
                   _dict(b.get("params"), "params"), _float(b.get("deadline_s", 30.0), "deadline_s"))


@dataclass(frozen=True)
class SenseRequest:
    KIND: ClassVar[str] = "sense?"
    robot: int
    step: int

    def body(self) -> dict[str, Any]:
        return {"robot": self.robot, "step": self.step}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "SenseRequest":
        return cls(limits.robot(b.get("robot")), limits.step(b.get("step")))


@dataclass(frozen=True)
class ObservationMsg:
    """A robot's 3x3 window at one step (the world's reply to a sense query, then shared)."""

    KIND: ClassVar[str] = "obs"
    robot: int
    step: int
    cell: tuple[int, int]
    window: tuple[int, int, int, int]  # r0, r1, c0, c1 (clipped window bounds, half-open)
    obstacles: list[bool]
    targets: list[tuple[int, int]] = field(default_factory=list)

    def body(self) -> dict[str, Any]:
        return {"robot": self.robot, "step": self.step, "cell": list(self.cell), "window": list(self.window),
                "obstacles": [bool(x) for x in self.obstacles], "targets": [list(t) for t in self.targets]}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "ObservationMsg":
        cell = _cell(b.get("cell"), "cell", limits.shape)
        win = _list(b.get("window"), "window", 4)
        if len(win) != 4:
            raise ProtocolError("window: [r0, r1, c0, c1]")
        r0, r1, c0, c1 = (_int(x, "window") for x in win)
        expected = (max(cell[0] - 1, 0), cell[0] + 2, max(cell[1] - 1, 0), cell[1] + 2)
        if limits.shape is not None:
            expected = (expected[0], min(expected[1], limits.shape[0]), expected[2], min(expected[3], limits.shape[1]))
        if (r0, r1, c0, c1) != expected:
            raise ProtocolError("window: not the clipped 3x3 window of cell")
        obstacles = _list(b.get("obstacles"), "obstacles", 9)
        if len(obstacles) != (r1 - r0) * (c1 - c0) or not all(isinstance(x, bool) for x in obstacles):
            raise ProtocolError("obstacles: one bool per window cell")
        targets = _cells(b.get("targets", []), "targets", limits.shape, 9)
        if any(not (r0 <= r < r1 and c0 <= c < c1) for r, c in targets):
            raise ProtocolError("targets: outside the window")
        if obstacles[(cell[0] - r0) * (c1 - c0) + (cell[1] - c0)]:
            raise ProtocolError("cell: a robot cannot stand on an obstacle")
        return cls(limits.robot(b.get("robot")), limits.step(b.get("step")), cell, (r0, r1, c0, c1), obstacles, targets)

    def obstacle_window(self) -> np.ndarray:
        r0, r1, c0, c1 = self.window
        return np.array(self.obstacles, bool).reshape(r1 - r0, c1 - c0)


@dataclass(frozen=True)
class TokenMsg:
    """The decision token of Algorithm 4, from one robot to its successor in the order."""

    KIND: ClassVar[str] = "token"
    step: int
    to: int
    order: list[int]
    decided: list[tuple[int, int, int]]  # (robot, row, col) next cells so far
    planned: list[tuple[int, int]]
    vbin_q: bytes | None
    vbin_searched: bytes | None
    extra: dict[str, Any]

    def body(self) -> dict[str, Any]:
        return {"step": self.step, "to": self.to, "order": self.order, "decided": [list(d) for d in self.decided],
                "planned": [list(c) for c in self.planned], "vbin_q": self.vbin_q,
                "vbin_searched": self.vbin_searched, "extra": self.extra}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "TokenMsg":
        order = [limits.robot(x, "order") for x in _list(b.get("order"), "order", 100_000)]
        if len(set(order)) != len(order):
            raise ProtocolError("order: repeated robot")
        decided = []
        for d in _list(b.get("decided"), "decided", 100_000):
            d = _list(d, "decided", 3)
            if len(d) != 3:
                raise ProtocolError("decided: [robot, row, col]")
            r, c = _cell(d[1:], "decided", limits.shape)
            decided.append((limits.robot(d[0], "decided"), r, c))
        vq, vs = b.get("vbin_q"), b.get("vbin_searched")
        if limits.shape is not None:
            n = limits.shape[0] * limits.shape[1]
            vq = None if vq is None else _bytes(vq, "vbin_q", n * 8)
            vs = None if vs is None else _bytes(vs, "vbin_searched", (n + 7) // 8)
        if (vq is None) != (vs is None):
            raise ProtocolError("vbin: both parts or none")
        return cls(limits.step(b.get("step")), limits.robot(b.get("to"), "to"), order, decided,
                   _cells(b.get("planned"), "planned", limits.shape, slack=8), vq, vs, _dict(b.get("extra", {}), "extra"))


@dataclass(frozen=True)
class MoveMsg:
    KIND: ClassVar[str] = "move"
    robot: int
    step: int
    cell: tuple[int, int]  # the next cell (== current for a stay)
    path: list[tuple[int, int]]
    #: where this robot's step went, in ms: "sense" (query), "exchange" (waiting for everyone's
    #: observations + BIN update), "token" (waiting for the predecessor), "decide" (planning)
    timing: dict[str, float] = field(default_factory=dict)
    #: the robots the decision chain went around for this decision (it planned on the input of
    #: the first of them), and those of them whose moves it kept clear of; empty normally
    around: list[int] = field(default_factory=list)
    kept: list[int] = field(default_factory=list)

    TIMING_KEYS: ClassVar[tuple[str, ...]] = ("sense", "exchange", "token", "decide")

    def body(self) -> dict[str, Any]:
        out = {"robot": self.robot, "step": self.step, "cell": list(self.cell),
               "path": [list(c) for c in self.path], "timing": self.timing}
        if self.around:
            out.update(around=list(self.around), kept=list(self.kept))
        return out

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "MoveMsg":
        timing = _dict(b.get("timing", {}), "timing")
        if not set(timing) <= set(cls.TIMING_KEYS):
            raise ProtocolError("timing: unknown keys")
        around = [limits.robot(r, "around") for r in _list(b.get("around", []), "around", 4096)]
        kept = [limits.robot(r, "kept") for r in _list(b.get("kept", []), "kept", 4096)]
        if not set(kept) <= set(around):
            raise ProtocolError("kept: robots that were not gone around")
        return cls(limits.robot(b.get("robot")), limits.step(b.get("step")), _cell(b.get("cell"), "cell", limits.shape),
                   _cells(b.get("path"), "path", limits.shape, 64, slack=8),
                   {k: _float(v, "timing") for k, v in timing.items()}, around, kept)


@dataclass(frozen=True)
class StepMsg:
    """World -> all: step ``step`` begins at ``positions``; ``final`` ends the run."""

    KIND: ClassVar[str] = "step"
    step: int
    positions: list[tuple[int, int]]
    alive: list[bool]
    coverage: float
    final: bool = False
    refused: list[tuple[int, str]] = field(default_factory=list)

    def body(self) -> dict[str, Any]:
        return {"step": self.step, "positions": [list(p) for p in self.positions], "alive": self.alive,
                "coverage": self.coverage, "final": self.final, "refused": [list(r) for r in self.refused]}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "StepMsg":
        positions = _cells(b.get("positions"), "positions", limits.shape)
        alive = _list(b.get("alive"), "alive")
        if (limits.robots is not None and len(positions) != limits.robots) or len(alive) != len(positions) \
                or not all(isinstance(a, bool) for a in alive):
            raise ProtocolError("positions/alive: one per robot")
        final = b.get("final", False)
        if not isinstance(final, bool):
            raise ProtocolError("final: expected a bool")
        refused = [(limits.robot(r[0]), _str(r[1], "reason", 64)) for r in
                   (_list(x, "refused", 2) for x in _list(b.get("refused", []), "refused"))]
        return cls(limits.step(b.get("step")), positions, alive, _float(b.get("coverage"), "coverage"), final, refused)


@dataclass(frozen=True)
class StateMsg:
    """The world's copy of the shared belief after step ``step``'s sensing and BIN update."""

    KIND: ClassVar[str] = "state"
    step: int
    searched: bytes  # packed bool grid
    obstacle: bytes  # packed bool grid: known obstacles
    q: bytes  # float64 grid: BIN activity
    headings: list[int]  # each robot's last heading, -1 for none

    def body(self) -> dict[str, Any]:
        return {"step": self.step, "searched": self.searched, "obstacle": self.obstacle, "q": self.q,
                "headings": self.headings}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "StateMsg":
        if limits.shape is None:
            raise ProtocolError("state: the receiver does not know the map size")
        n = limits.shape[0] * limits.shape[1]
        headings = [_int(h, "headings", -1, 7) for h in _list(b.get("headings"), "headings", 100_000)]
        if limits.robots is not None and len(headings) != limits.robots:
            raise ProtocolError("headings: one per robot")
        return cls(limits.step(b.get("step")), _bytes(b.get("searched"), "searched", (n + 7) // 8),
                   _bytes(b.get("obstacle"), "obstacle", (n + 7) // 8), _bytes(b.get("q"), "q", n * 8), headings)


@dataclass(frozen=True)
class DoneMsg:
    KIND: ClassVar[str] = "done"
    result: dict[str, Any]
    ok: bool = True
    reason: str = ""
    #: per step: {"step_ms", "move_ms", and the max over robots of each MoveMsg timing key}
    timing: list[dict[str, float]] = field(default_factory=list)

    def body(self) -> dict[str, Any]:
        return {"result": self.result, "ok": self.ok, "reason": self.reason, "timing": self.timing}

    @classmethod
    def parse(cls, b: dict, limits: Limits) -> "DoneMsg":
        ok = b.get("ok", True)
        if not isinstance(ok, bool):
            raise ProtocolError("ok: expected a bool")
        timing = [{k: _float(v, "timing") for k, v in _dict(t, "timing").items()}
                  for t in _list(b.get("timing", []), "timing")]
        return cls(_dict(b.get("result"), "result"), ok, _str(b.get("reason", ""), "reason"), timing)


MESSAGES: dict[str, type] = {m.KIND: m for m in (RunConfig, SenseRequest, ObservationMsg, TokenMsg, MoveMsg, StepMsg,
                                                  StateMsg, DoneMsg)}


# ------------------------------------------------------------------------------ envelope

SECRET_ENV = "BINSWARM_SECRET"
MAC_BYTES = 16


def secret_from_env() -> bytes | None:
    """The run secret from the environment (hex), or None for an unauthenticated run."""
    text = os.environ.get(SECRET_ENV, "").strip()
    if not text:
        return None
    try:
        return bytes.fromhex(text)
    except ValueError:
        raise ProtocolError(f"{SECRET_ENV} must be hex") from None


def _mac(secret: bytes, packed: bytes) -> bytes:
    return hmac.new(secret, packed, hashlib.sha256).digest()[:MAC_BYTES]


class Encoder:
    """One per sender: stamps the envelope, counts the sequence, signs when the run has a secret."""

    def __init__(self, run: str, sender: str, secret: bytes | None = None) -> None:
        self.run, self.sender, self.seq, self.secret = run, sender, 0, secret
        self._lock = threading.Lock()  # replies are encoded on zenoh's threads

    def encode(self, msg: Any) -> bytes:
        with self._lock:
            seq = self.seq
            self.seq += 1
        env = {"v": SCHEMA_VERSION, "kind": msg.KIND, "run": self.run, "sender": self.sender,
               "seq": seq, "t": time.time_ns(), "body": msg.body()}
        if self.secret is None:
            return msgpack.packb(env, use_bin_type=True)
        env["mac"] = _mac(self.secret, msgpack.packb(env, use_bin_type=True))
        return msgpack.packb(env, use_bin_type=True)


@dataclass(frozen=True)
class Envelope:
    kind: str
    run: str
    sender: str
    seq: int
    t: int
    msg: Any


def unpack_envelope(payload: bytes) -> dict:
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes is over the {MAX_PAYLOAD} limit")
    try:
        env = msgpack.unpackb(payload, raw=False, strict_map_key=True, max_bin_len=MAX_PAYLOAD)
    except Exception as e:  # msgpack raises several types for garbage
        raise ProtocolError(f"not msgpack: {type(e).__name__}") from None
    return _dict(env, "envelope")


def check_mac(env: dict, secret: bytes) -> None:
    mac = env.pop("mac", None)
    if not isinstance(mac, bytes) or len(mac) != MAC_BYTES:
        raise ProtocolError("unsigned message in a run with a secret")
    if not hmac.compare_digest(mac, _mac(secret, msgpack.packb(env, use_bin_type=True))):
        raise ProtocolError("bad signature")


def decode(payload: bytes, run: str, key: str | None = None, limits: Limits = Limits(),
           expect: type | tuple[type, ...] | None = None, secret: bytes | None = None) -> Envelope:
    """Validate and parse one payload; raises ProtocolError for anything not ours or not sound.

    With ``secret`` the envelope's MAC must verify; without, a MAC is ignored.
    """
    env = unpack_envelope(payload)
    if secret is not None:
        check_mac(env, secret)
    if env.get("v") != SCHEMA_VERSION:
        raise ProtocolError(f"schema version {env.get('v')!r}, expected {SCHEMA_VERSION}")
    if env.get("run") != run:
        raise ProtocolError(f"foreign run id {str(env.get('run'))[:40]!r}")
    kind = _str(env.get("kind"), "kind", 16)
    cls = MESSAGES.get(kind)
    if cls is None:
        raise ProtocolError(f"unknown message kind {kind!r}")
    if expect is not None and not issubclass(cls, expect):
        raise ProtocolError(f"unexpected message kind {kind!r}")
    sender = _str(env.get("sender"), "sender", 64)
    if key is not None:
        owner = owner_of_key(run, key)
        if owner is None:
            raise ProtocolError(f"key {key!r} is not part of the protocol")
        if owner == "*robot":
            if robot_of_role(sender) is None:
                raise ProtocolError(f"{sender!r} may not publish on {key!r}")
        elif owner != sender:
            raise ProtocolError(f"{sender!r} may not publish on {key!r} (owned by {owner})")
    seq = _int(env.get("seq"), "seq", 0)
    t = _int(env.get("t"), "t", 0)
    msg = cls.parse(_dict(env.get("body"), "body"), limits)
    if key is not None and hasattr(msg, "robot") and owner_of_key(run, key) == sender and sender != "world":
        if role_of_robot(msg.robot) != sender:
            raise ProtocolError(f"{sender!r} sent a message about robot {msg.robot}")
    return Envelope(kind, env["run"], sender, seq, t, msg)
