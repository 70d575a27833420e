"""Everything on the bus: key expressions and message schemas, in one place.

Every key lives under ``binswarm/<run-id>/``. Every payload is a msgpack map, the *envelope*:

    {"v": SCHEMA_VERSION, "kind": str, "run": str, "sender": str, "seq": int, "t": int ns, "body": {...}}

``sender`` names the process ("world", "robot3", "supervisor"), ``seq`` counts that sender's
messages from 0 (recordings find gaps and duplicates with it). The messages are msgspec structs:
their annotations state the types, the lengths and the fixed ranges, which msgspec checks while it
decodes; what depends on the run (the map size, the robot count) or ties fields together is each
message's ``check``. ``decode`` adds the envelope: the run id, and that the sender owns the key it
published on. Anything that fails raises :class:`ProtocolError`, which receivers log and drop.

Ownership of a key is only as good as the sender field, which any client on the bus can write.
A secured run (the default of `swarm launch`) therefore pins it below the application: Zenoh's
mutual TLS admits only processes holding a certificate of the run's CA (:mod:`swarm.net.credentials`),
whose common name is the role, and the router's access control (:mod:`swarm.net.acl`) lets each
common name put only on the keys it owns. A message a receiver gets on ``robot/3/...`` was put by
the holder of robot3's certificate, and :func:`decode` checks the sender it names against that
owner: the name is checked against the authenticated identity.

On top of that every envelope of a secured run carries
- ``"n"``, the run's nonce (random per launch): a message of another run with the same run id
  is refused, even one put by a legitimate holder of the same CA's certificate;
- ``"i"``, the sender's incarnation (its start time, ns): with ``seq``, receivers refuse a
  message on a key that is not newer than the last one from that sender (:class:`Freshness`);
- ``"sig"``, Ed25519 over SHA-256(msgpack(envelope without sig)) with the sender's certificate key, so
  a recording, which keeps only the certificates, proves who said what (:func:`verify_signature`).

Recordings made before that were signed with a run-wide HMAC secret (``"mac"``); ``decode(...,
secret=)`` still checks those.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Annotated, Any, ClassVar, Literal, Protocol, Union

import msgpack
import msgspec
import numpy as np
from msgspec import Meta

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


def key_obs_served(run: str, robot: int | str = "*") -> str:
    """(Recordings made before the world sent :func:`key_sensed`) an observation the world
    served on request to a robot that missed a peer's; read, no longer written."""
    return f"{root(run)}/world/served/obs/{robot}"


def key_state_served(run: str) -> str:
    """World -> all: the state the world served through :func:`key_state`, published once per
    step, so that a recording holds what a resynchronised robot planned on; in a recorded run
    also every few steps and after a recorder came back (swarm.net.world: keyframes, where a
    verification picks up again after a gap)."""
    return f"{root(run)}/world/served/state"


def key_state(run: str) -> str:
    """Queryable (world): the shared map and BIN after the current step's sensing, for a robot
    that resumes, restarts or rejoins."""
    return f"{root(run)}/world/state"


def key_step(run: str) -> str:
    """World -> all: a step begins (positions after the previous move, coverage)."""
    return f"{root(run)}/world/step"


def key_sensed(run: str) -> str:
    """World -> robots: every robot's observation of the step, in one message, published just
    before the step event (:class:`SensedMsg`)."""
    return f"{root(run)}/world/sensed"


def key_moves_query(run: str) -> str:
    """Queryable (world): the moves of the current step it has so far, for a robot that goes
    around robots in the decision chain (:class:`MovesMsg`)."""
    return f"{root(run)}/world/moves"


def key_move_served(run: str, robot: int | str = "*") -> str:
    """World -> all: a move the world served through :func:`key_moves_query`, published once."""
    return f"{root(run)}/world/served/move/{robot}"


def key_done(run: str) -> str:
    """World -> all: the run result (the binswarm.run/1 JSON document, :meth:`RunResult.to_json`)."""
    return f"{root(run)}/world/done"


def key_end(run: str) -> str:
    """Supervisor -> all: the launch is ending before its run did (stopped or failed): every robot
    stops, those started elsewhere too, instead of waiting out their timeout (:class:`EndMsg`);
    a finished run's robots stop on the world's done."""
    return f"{root(run)}/supervisor/end"


def key_obs(run: str, robot: int | str = "*") -> str:
    """(Recordings made before the world sent :func:`key_sensed`) a robot's observation of one
    step, published to all robots; read, no longer written."""
    return f"{root(run)}/robot/{robot}/obs"


def key_token(run: str, sender: int | str = "*", to: int | str = "*") -> str:
    """Predecessor -> robot: the decision token (VBIN, planned paths) ``sender`` hands to ``to``.
    On the sender's own keys, so that the router's access control pins who sent it."""
    return f"{root(run)}/robot/{sender}/token/{to}"


def key_token_legacy(run: str, to: int | str = "*") -> str:
    """(Recordings made before tokens went on their sender's keys) a token addressed to ``to``,
    which any robot could put; read, no longer written."""
    return f"{root(run)}/robot/{to}/token"


def key_part(run: str, sender: int | str = "*", to: int | str = "*") -> str:
    """Robot -> robot, local chains: what ``sender``'s decision wrote into the token
    (:class:`PartMsg`), for ``to``, a robot that waits for it. On the sender's own keys."""
    return f"{root(run)}/robot/{sender}/part/{to}"


def key_move(run: str, robot: int | str = "*") -> str:
    """Robot -> world: its chosen next cell and planned path."""
    return f"{root(run)}/robot/{robot}/move"


def key_held(run: str, robot: int | str = "*") -> str:
    """Queryable (robot): where the decision chain of a step is at this robot (:class:`HeldMsg`),
    for a robot later in the order that waited too long for its token."""
    return f"{root(run)}/robot/{robot}/held"


def key_held_served(run: str, robot: int | str = "*") -> str:
    """Robot -> all: a :class:`HeldMsg` with a token it served through :func:`key_held`,
    published once, so that a recording holds every token a decision was made on."""
    return f"{root(run)}/robot/{robot}/served"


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
    if parts == ["supervisor", "end"]:
        return "supervisor"
    if parts[0] == "robot" and len(parts) == 4 and parts[1].isdigit() and parts[2] in ("part", "token") \
            and parts[3].isdigit():
        return role_of_robot(int(parts[1]))
    if parts[0] == "robot" and len(parts) == 3 and parts[1].isdigit():
        if parts[2] == "token":
            return "*robot"  # (legacy recordings) any robot could hand the token to this one
        return role_of_robot(int(parts[1]))
    return None


# ------------------------------------------------------------------------------ field types

NonNeg = Annotated[int, Meta(ge=0)]
Finite = Annotated[float, Meta(ge=-sys.float_info.max, le=sys.float_info.max)]  # NaN fails both
Cell = tuple[int, int]  # (row, col); planned paths may leave the map by a few cells
MapCell = tuple[NonNeg, NonNeg]  # a cell on the map: the upper bounds are the receiver's (Limits)
Text = Annotated[str, Meta(max_length=4096)]
Name = Annotated[str, Meta(max_length=64)]
PHASES = ("sense", "exchange", "token", "decide")
RX = ("rx_bytes", "rx_msgs")  # what the robot's bus received during the step (MoveMsg.timing)


def _upto(n: int, item: Any) -> Any:
    return Annotated[list[item], Meta(max_length=n)]


def _plain(depth: int) -> Any:
    """JSON values with string keys, at most ``depth`` containers deep: the free-form parts
    (params, planner extras, the result) come from JSON-like documents and go back into them."""
    value: Any = Union[None, bool, int, float, str]
    for _ in range(depth):
        value = Union[None, bool, int, float, str, list[value], dict[str, value]]
    return dict[str, value]


Plain = _plain(6)  # the result document nests 4 deep; each level more doubles the decoders' setup time


@dataclass(frozen=True)
class Limits:
    """What a receiver knows about the run, to check ranges against (None: unknown, unchecked)."""

    shape: tuple[int, int] | None = None
    robots: int | None = None
    steps: int | None = None

    def check_robots(self, name: str, robots: Iterable[int]) -> None:
        if self.robots is not None and any(r >= self.robots for r in robots):
            raise ProtocolError(f"{name}: robot out of range [0, {self.robots - 1}]")

    def check_robot_step(self, robot: int, step: int) -> None:
        self.check_robots("robot", (robot,))
        self.check_step(step)

    def check_step(self, step: int) -> None:
        if self.steps is not None and step > self.steps:
            raise ProtocolError(f"step: {step} out of range [0, {self.steps}]")

    def check_cells(self, name: str, cells: Iterable[Cell], slack: int = 0) -> None:
        """Every cell on the map, or at most ``slack`` cells off it."""
        if self.shape is None:
            return
        h, w = self.shape
        for r, c in cells:
            if not (-slack <= r < h + slack and -slack <= c < w + slack):
                raise ProtocolError(f"{name}: cell {[r, c]} outside the {h}x{w} map")

    def check_grid(self, name: str, data: bytes, per_cell: int | None) -> None:
        """A packed grid of the map's size: ``per_cell`` bytes a cell, None for a bit a cell."""
        if self.shape is None:
            return
        n = self.shape[0] * self.shape[1]
        if len(data) != ((n + 7) // 8 if per_cell is None else n * per_cell):
            raise ProtocolError(f"{name}: {len(data)} bytes do not fit {self.shape}")


def pack_bool_grid(a: np.ndarray) -> bytes:
    return np.packbits(np.asarray(a, bool).ravel()).tobytes()


def unpack_bool_grid(b: bytes, shape: tuple[int, int]) -> np.ndarray:
    Limits(shape).check_grid("bool grid", b, None)
    return np.unpackbits(np.frombuffer(b, np.uint8), count=shape[0] * shape[1]).astype(bool).reshape(shape)


def pack_float_grid(a: np.ndarray) -> bytes:
    """float64, little-endian: exact, so a VBIN is bit-identical after a hop."""
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def unpack_float_grid(b: bytes, shape: tuple[int, int], lo: float, hi: float) -> np.ndarray:
    Limits(shape).check_grid("float grid", b, 8)
    a = np.frombuffer(b, "<f8").reshape(shape).astype(float)
    if not np.isfinite(a).all() or a.min(initial=lo) < lo - 1e-9 or a.max(initial=hi) > hi + 1e-9:
        raise ProtocolError("float grid: values outside the BIN's range")
    return a


# ------------------------------------------------------------------------------ messages

class Message(msgspec.Struct, frozen=True):
    """A message body, immutable like every subclass: encoded as a map of its fields, in their order."""

    KIND: ClassVar[str]

    def check(self, limits: Limits) -> None:
        """What the annotations cannot say: ranges that depend on the run, relations between fields."""


class RunConfig(Message):
    """Served by the world: what any robot (local or remote) needs to join. No ground truth."""

    KIND: ClassVar[str] = "config"
    map_source: Text
    height: Annotated[int, Meta(ge=1, le=100_000)]
    width: Annotated[int, Meta(ge=1, le=100_000)]
    robots: Annotated[int, Meta(ge=1, le=100_000)]
    steps: NonNeg
    seed: NonNeg
    algorithm: Name
    starts: _upto(100_000, MapCell)
    params: Plain  # {"bin": {...}, "dmpc": {...}, "options": {...}}
    deadline_s: Finite = 30.0
    nonce: Annotated[bytes, Meta(max_length=64)] = b""  # the run's: every message of the run carries it

    def check(self, limits: Limits) -> None:
        Limits((self.height, self.width)).check_cells("starts", self.starts)
        if len(self.starts) != self.robots:
            raise ProtocolError("starts: one per robot")


class SenseRequest(Message):
    """A robot's query about one step (sense, state, moves, held): who asks, for which step."""

    KIND: ClassVar[str] = "sense?"
    robot: NonNeg
    step: NonNeg

    def check(self, limits: Limits) -> None:
        limits.check_robot_step(self.robot, self.step)


class ObservationMsg(Message):
    """A robot's 3x3 window at one step (the world's reply to a sense query, then shared)."""

    KIND: ClassVar[str] = "obs"
    robot: NonNeg
    step: NonNeg
    cell: MapCell
    window: tuple[int, int, int, int]  # r0, r1, c0, c1 (clipped window bounds, half-open)
    obstacles: _upto(9, bool)  # row-major over the window
    targets: _upto(9, MapCell) = []

    def check(self, limits: Limits) -> None:
        limits.check_robot_step(self.robot, self.step)
        limits.check_cells("cell", (self.cell,))
        (r, c), (r0, r1, c0, c1) = self.cell, self.window
        h, w = limits.shape or (r + 2, c + 2)
        if self.window != (max(r - 1, 0), min(r + 2, h), max(c - 1, 0), min(c + 2, w)):
            raise ProtocolError("window: not the clipped 3x3 window of cell")
        if len(self.obstacles) != (r1 - r0) * (c1 - c0):
            raise ProtocolError("obstacles: one bool per window cell")
        if any(not (r0 <= tr < r1 and c0 <= tc < c1) for tr, tc in self.targets):
            raise ProtocolError("targets: outside the window")
        if self.obstacles[(r - r0) * (c1 - c0) + (c - c0)]:
            raise ProtocolError("cell: a robot cannot stand on an obstacle")


class TokenMsg(Message):
    """The decision token of Algorithm 4, from one robot to its successor in the order."""

    KIND: ClassVar[str] = "token"
    step: NonNeg
    to: NonNeg
    order: _upto(100_000, NonNeg)
    decided: _upto(100_000, tuple[NonNeg, NonNeg, NonNeg])  # (robot, row, col) next cells so far
    planned: _upto(100_000, Cell)
    vbin_q: bytes | None = None  # float64 grid (pack_float_grid)
    vbin_searched: bytes | None = None  # packed bool grid (pack_bool_grid)
    extra: Plain = {}

    def check(self, limits: Limits) -> None:
        limits.check_step(self.step)
        limits.check_robots("to", (self.to,))
        limits.check_robots("order", self.order)
        if len(set(self.order)) != len(self.order):
            raise ProtocolError("order: repeated robot")
        limits.check_robots("decided", (d[0] for d in self.decided))
        limits.check_cells("decided", (d[1:] for d in self.decided))
        limits.check_cells("planned", self.planned, slack=8)
        if (self.vbin_q is None) != (self.vbin_searched is None):
            raise ProtocolError("vbin: both parts or none")
        if self.vbin_q is not None:
            limits.check_grid("vbin_q", self.vbin_q, 8)
            limits.check_grid("vbin_searched", self.vbin_searched, None)


class PartMsg(Message, omit_defaults=True):
    """Local chains (swarm.core.chains.Part): what ``robot``'s decision of ``step`` wrote into the
    token, for ``to``, a later robot within the separation. ``q``/``swept``: the VBIN patch
    ``rows`` x ``cols`` (half-open), float64 and packed bools; none for a planner without a VBIN."""

    KIND: ClassVar[str] = "part"
    robot: NonNeg
    step: NonNeg
    to: NonNeg
    cell: MapCell  # its next cell
    path: _upto(64, Cell)
    rows: tuple[NonNeg, NonNeg] = (0, 0)
    cols: tuple[NonNeg, NonNeg] = (0, 0)
    q: bytes | None = None
    swept: bytes | None = None

    def check(self, limits: Limits) -> None:
        limits.check_robot_step(self.robot, self.step)
        limits.check_robots("to", (self.to,))
        limits.check_cells("cell", (self.cell,))
        limits.check_cells("path", self.path, slack=8)
        if (self.q is None) != (self.swept is None):
            raise ProtocolError("part: both VBIN parts or none")
        if self.q is None:
            return
        (r0, r1), (c0, c1) = self.rows, self.cols
        if not (r0 < r1 and c0 < c1):
            raise ProtocolError("part: an empty patch")
        if limits.shape is not None and (r1 > limits.shape[0] or c1 > limits.shape[1]):
            raise ProtocolError(f"part: patch outside the {limits.shape[0]}x{limits.shape[1]} map")
        Limits(self.patch_shape()).check_grid("q", self.q, 8)
        Limits(self.patch_shape()).check_grid("swept", self.swept, None)

    def patch_shape(self) -> tuple[int, int]:
        return self.rows[1] - self.rows[0], self.cols[1] - self.cols[0]


class MoveMsg(Message, omit_defaults=True):
    """A robot's chosen next cell and planned path. Empty ``timing``, ``around`` and ``kept`` are
    left off the wire and read back empty: a move that went around no one carries neither."""

    KIND: ClassVar[str] = "move"
    TIMING_KEYS: ClassVar[tuple[str, ...]] = PHASES + RX
    robot: NonNeg
    step: NonNeg
    cell: MapCell  # the next cell (== current for a stay)
    path: _upto(64, Cell)
    #: where this robot's step went, in ms: "sense" (query), "exchange" (waiting for everyone's
    #: observations + BIN update), "token" (waiting for the predecessor), "decide" (planning);
    #: "rx_bytes", "rx_msgs": what the robot received since its previous move (counts, not ms)
    timing: dict[Literal[PHASES + RX], Finite] = {}
    #: the robots the decision chain went around for this decision (it planned on the input of
    #: the first of them), and those of them whose moves it kept clear of; empty normally
    around: _upto(4096, NonNeg) = []
    kept: _upto(4096, NonNeg) = []

    def check(self, limits: Limits) -> None:
        limits.check_robot_step(self.robot, self.step)
        limits.check_cells("cell", (self.cell,))
        limits.check_cells("path", self.path, slack=8)
        limits.check_robots("around", self.around)
        if not set(self.kept) <= set(self.around):
            raise ProtocolError("kept: robots that were not gone around")


class StepMsg(Message):
    """World -> all: step ``step`` begins at ``positions``; ``final`` ends the run."""

    KIND: ClassVar[str] = "step"
    step: NonNeg
    positions: _upto(100_000, MapCell)
    alive: _upto(1_000_000, bool)
    coverage: Finite
    final: bool = False
    refused: _upto(1_000_000, tuple[NonNeg, Name]) = []  # (robot, reason) of refused moves

    def check(self, limits: Limits) -> None:
        limits.check_step(self.step)
        limits.check_cells("positions", self.positions)
        if (limits.robots is not None and len(self.positions) != limits.robots) \
                or len(self.alive) != len(self.positions):
            raise ProtocolError("positions/alive: one per robot")
        limits.check_robots("refused", (r for r, _ in self.refused))


class SensedMsg(Message):
    """World -> robots: every counted robot's observation of step ``step`` (the world senses for
    all of them), so that each robot receives one message instead of one per peer."""

    KIND: ClassVar[str] = "sensed"
    step: NonNeg
    observations: _upto(100_000, ObservationMsg)

    def check(self, limits: Limits) -> None:
        limits.check_step(self.step)
        robots = [o.robot for o in self.observations]
        if len(set(robots)) != len(robots):
            raise ProtocolError("observations: repeated robot")
        for o in self.observations:
            if o.step != self.step:
                raise ProtocolError("observations: not of this step")
            o.check(limits)


class MovesMsg(Message):
    """The world's reply to a moves query: the moves of step ``step`` it has received so far."""

    KIND: ClassVar[str] = "moves"
    step: NonNeg
    moves: _upto(100_000, MoveMsg)

    def check(self, limits: Limits) -> None:
        limits.check_step(self.step)
        for m in self.moves:
            if m.step != self.step:
                raise ProtocolError("moves: not of this step")
            m.check(limits)


class HeldMsg(Message):
    """A robot's reply to a held query: where step ``step``'s decision chain is at ``robot``.

    ``stage`` 0: it has not received its input (or sits the step out); 1: it holds its input --
    ``token`` is the token it received (None for the first robot in the order, which starts the
    chain) -- and has not handed a token on; 2: it handed ``token`` on to its successor.
    ``age_ms``: for how long it has been at that stage. A robot that went around others in the
    chain plans on no received token: it answers 0 until it hands its token on."""

    KIND: ClassVar[str] = "held"
    robot: NonNeg
    step: NonNeg
    stage: Annotated[int, Meta(ge=0, le=2)]
    age_ms: Annotated[float, Meta(ge=0, le=sys.float_info.max)] = 0.0
    token: TokenMsg | None = None

    def check(self, limits: Limits) -> None:
        limits.check_robot_step(self.robot, self.step)
        if self.token is not None:
            if self.stage == 0 or self.token.step != self.step or (self.stage == 1 and self.token.to != self.robot):
                raise ProtocolError("token: not what this robot holds at this stage")
            self.token.check(limits)


class StateMsg(Message):
    """The world's copy of the shared belief after step ``step``'s sensing and BIN update."""

    KIND: ClassVar[str] = "state"
    step: NonNeg
    searched: bytes  # packed bool grid
    obstacle: bytes  # packed bool grid: known obstacles
    q: bytes  # float64 grid: BIN activity
    headings: _upto(100_000, Annotated[int, Meta(ge=-1, le=7)])  # each robot's last heading, -1 for none

    def check(self, limits: Limits) -> None:
        if limits.shape is None:
            raise ProtocolError("state: the receiver does not know the map size")
        limits.check_step(self.step)
        if limits.robots is not None and len(self.headings) != limits.robots:
            raise ProtocolError("headings: one per robot")
        limits.check_grid("searched", self.searched, None)
        limits.check_grid("obstacle", self.obstacle, None)
        limits.check_grid("q", self.q, 8)


class DoneMsg(Message):
    KIND: ClassVar[str] = "done"
    result: Plain
    ok: bool = True
    reason: Text = ""
    #: per step: {"step_ms", "move_ms", and the max over robots of each MoveMsg timing key}
    timing: _upto(1_000_000, dict[str, Finite]) = []


class EndMsg(Message):
    """The launch is ending before its run did; ``reason`` says how ("stopped" or "failed")."""

    KIND: ClassVar[str] = "end"
    reason: Text = ""


MESSAGES: dict[str, type[Message]] = {m.KIND: m for m in (RunConfig, SenseRequest, ObservationMsg, TokenMsg, PartMsg,
                                                           MoveMsg, StepMsg, SensedMsg, MovesMsg, HeldMsg, StateMsg,
                                                           DoneMsg, EndMsg)}


# ------------------------------------------------------------------------------ envelope

MAC_BYTES = 16
#: how Encoder ends an envelope signed with a (legacy) run secret: the key "mac" and a bin 8 of MAC_BYTES
_MAC_ENTRY = b"\xa3mac\xc4" + bytes([MAC_BYTES])
SIG_BYTES = 64
#: how Encoder ends an envelope signed with the sender's key: the key "sig" and a bin 8 of SIG_BYTES
_SIG_ENTRY = b"\xa3sig\xc4" + bytes([SIG_BYTES])
NONCE_BYTES = 8


class Signer(Protocol):
    """What signs a sender's envelopes (swarm.net.credentials.EnvelopeSigner)."""

    def sign(self, data: bytes) -> bytes: ...


def _mac(secret: bytes, packed: bytes) -> bytes:
    """(Legacy recordings) HMAC-SHA256, imported here: hashlib maps OpenSSL's libcrypto (4 MB of a
    robot's memory) and no live process needs it any more."""
    import hashlib
    import hmac

    return hmac.new(secret, packed, hashlib.sha256).digest()[:MAC_BYTES]


def _as_builtin(obj: Any) -> Any:
    """msgspec's hook for what it does not encode itself: subclasses of the builtin types (numpy's
    float64 is a float) go on the wire as their base type, as msgpack's packb writes them."""
    for base in (int, float, str, bytes, list, tuple, dict):
        if isinstance(obj, base):
            return base(obj)
    raise NotImplementedError(f"cannot encode {type(obj).__name__}")


_ENCODER = msgspec.msgpack.Encoder(enc_hook=_as_builtin)


class Encoder:
    """One per sender: stamps the envelope, counts the sequence, signs.

    ``signer`` (the sender's certificate key) appends ``sig``; ``nonce`` and ``incarnation``
    (secured runs, see the module's docstring) add ``n`` and ``i``; ``secret`` appends the legacy
    ``mac`` (kept to check that recordings made with it still read back byte for byte). msgspec
    writes what msgpack's packb writes for these types (smallest integer forms, float64, bin for
    bytes, maps in insertion or field order), so a reader that re-encodes a decoded envelope gets
    the signed bytes back."""

    def __init__(self, run: str, sender: str, secret: bytes | None = None, signer: Signer | None = None,
                 nonce: bytes = b"", incarnation: int | None = None) -> None:
        self.run, self.sender, self.seq, self.secret, self.signer = run, sender, 0, secret, signer
        self.nonce, self.incarnation = nonce, incarnation
        self._lock = threading.Lock()  # replies are encoded on zenoh's threads

    def encode(self, msg: Message) -> bytes:
        with self._lock:
            seq = self.seq
            self.seq += 1
        env: dict[str, Any] = {"v": SCHEMA_VERSION, "kind": msg.KIND, "run": self.run, "sender": self.sender,
                               "seq": seq, "t": time.time_ns(), "body": msg}
        if self.nonce:
            env["n"] = self.nonce
        if self.incarnation is not None:
            env["i"] = self.incarnation
        packed = _ENCODER.encode(env)
        if self.secret is not None:
            return _with_entry(packed, _MAC_ENTRY, _mac(self.secret, packed))
        return _signed(packed, self.signer)


def pack_envelope(env: dict, signer: Signer | None = None) -> bytes:
    """A raw envelope (a dict as :func:`unpack_envelope` gives it, without ``sig``) packed and
    signed as its sender's Encoder would: for tools and tests that rewrite recorded messages."""
    return _signed(msgpack.packb(env, use_bin_type=True), signer)


def _signed(packed: bytes, signer: Signer | None) -> bytes:
    """A packed envelope with its sender's signature appended (as is, without a signer)."""
    return packed if signer is None else _with_entry(packed, _SIG_ENTRY, signer.sign(packed))


def _with_entry(packed: bytes, entry: bytes, value: bytes) -> bytes:
    """``packed`` (a fixmap) with one more entry at its end: what encoding it with that entry gives."""
    head = packed[0]
    if not 0x80 <= head < 0x8F:
        raise ProtocolError("envelope too large to sign")
    return bytes([head + 1]) + packed[1:] + entry + value


def _signed_part(payload: bytes, entry: bytes, size: int) -> tuple[bytes, bytes] | None:
    """(the envelope as it was before ``entry`` was appended, the appended value), or None when
    ``payload`` does not end that way."""
    tail = len(entry) + size
    head = payload[0] if payload else 0
    if 0x81 <= head <= 0x8F and len(payload) > tail and payload[-tail:-size] == entry:
        return bytes([head - 1]) + payload[1:-tail], payload[-size:]
    return None


def signature_of(payload: bytes) -> tuple[bytes, bytes] | None:
    """(signed bytes, Ed25519 signature) of an envelope signed by its sender, else None."""
    return _signed_part(payload, _SIG_ENTRY, SIG_BYTES)


def verify_signature(payload: bytes, key: Any) -> bool:
    """Whether ``payload`` carries a valid signature by ``key`` (what checks a signer's
    signatures: swarm.net.credentials.EnvelopeVerifier)."""
    signed = signature_of(payload)
    if signed is None:
        return False
    try:
        key.verify(signed[1], signed[0])
    except Exception:  # cryptography's InvalidSignature
        return False
    return True


class Envelope(msgspec.Struct, frozen=True):
    """A received message that passed every check, with who sent it."""

    kind: str
    run: str
    sender: str
    seq: int
    t: int
    msg: Any
    incarnation: int = 0


class _Header(msgspec.Struct):
    """The envelope as it arrives; the body is decoded once its kind is known, the MAC is read
    from the bytes, other keys are ignored."""

    v: int
    kind: Annotated[str, Meta(max_length=16)]
    run: str
    sender: Name
    seq: NonNeg
    t: NonNeg
    body: msgspec.Raw
    n: Annotated[bytes, Meta(max_length=64)] = b""
    i: NonNeg = 0


_HEADER = msgspec.msgpack.Decoder(_Header)
_BODIES = {kind: msgspec.msgpack.Decoder(cls) for kind, cls in MESSAGES.items()}
_MALFORMED = (msgspec.DecodeError, msgspec.ValidationError, RecursionError)  # RecursionError: deep nesting


def unpack_envelope(payload: bytes) -> dict:
    """The envelope as a plain dict, unvalidated beyond being a map with string keys: for tools
    that look at raw traffic (sender hints, bus accounting, recorders)."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes is over the {MAX_PAYLOAD} limit")
    try:
        env = msgpack.unpackb(payload, raw=False, strict_map_key=True, max_bin_len=MAX_PAYLOAD)
    except Exception as e:  # msgpack raises several types for garbage
        raise ProtocolError(f"not msgpack: {type(e).__name__}") from None
    if not isinstance(env, dict) or not all(isinstance(k, str) for k in env):
        raise ProtocolError("envelope: expected a map with string keys")
    return env


def check_mac(env: dict, secret: bytes) -> None:
    """Pop ``env``'s MAC and check it against msgpack(the rest of ``env``): the definition."""
    mac = env.pop("mac", None)
    if not isinstance(mac, bytes) or len(mac) != MAC_BYTES:
        raise ProtocolError("unsigned message in a run with a secret")
    if mac != _mac(secret, msgpack.packb(env, use_bin_type=True)):  # offline only: timing is no concern
        raise ProtocolError("bad signature")


def _check_signed(payload: bytes, secret: bytes) -> None:
    """(Legacy recordings) refuse the payload unless its MAC verifies. An envelope as Encoder
    writes it (a fixmap ending in the mac entry) is checked on its own bytes; anything else goes
    through :func:`check_mac`."""
    signed = _signed_part(payload, _MAC_ENTRY, MAC_BYTES)
    if signed is not None and _mac(secret, signed[0]) == signed[1]:
        return
    check_mac(unpack_envelope(payload), secret)


def _check_sender(run: str, key: str, sender: str) -> str:
    """``sender`` may publish on ``key``; returns the key's owner."""
    owner = owner_of_key(run, key)
    if owner is None:
        raise ProtocolError(f"key {key!r} is not part of the protocol")
    if owner == "*robot":
        if robot_of_role(sender) is None:
            raise ProtocolError(f"{sender!r} may not publish on {key!r}")
    elif owner != sender:
        raise ProtocolError(f"{sender!r} may not publish on {key!r} (owned by {owner})")
    return owner


def decode(payload: bytes, run: str, key: str | None = None, limits: Limits = Limits(),
           expect: type | tuple[type, ...] | None = None, secret: bytes | None = None,
           nonce: bytes | None = None) -> Envelope:
    """Validate and parse one payload; raises ProtocolError for anything not ours or not sound.

    With ``nonce`` the envelope must carry it (a message of this run, not of another one with
    the same id). With ``secret`` (legacy recordings) its MAC must verify.
    """
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes is over the {MAX_PAYLOAD} limit")
    if secret is not None:
        _check_signed(payload, secret)
    try:
        env = _HEADER.decode(payload)
    except _MALFORMED as e:
        raise ProtocolError(f"envelope: {e}") from None
    if env.v != SCHEMA_VERSION:
        raise ProtocolError(f"schema version {env.v!r}, expected {SCHEMA_VERSION}")
    if env.run != run:
        raise ProtocolError(f"foreign run id {env.run[:40]!r}")
    if nonce is not None and env.n != nonce:
        raise ProtocolError("a message of another run with this run id (its nonce differs)")
    cls = MESSAGES.get(env.kind)
    if cls is None:
        raise ProtocolError(f"unknown message kind {env.kind!r}")
    if expect is not None and not issubclass(cls, expect):
        raise ProtocolError(f"unexpected message kind {env.kind!r}")
    owner = None if key is None else _check_sender(run, key, env.sender)
    try:
        msg = _BODIES[env.kind].decode(env.body)
    except _MALFORMED as e:
        raise ProtocolError(f"{env.kind}: {e}") from None
    msg.check(limits)
    if owner == env.sender != "world" and hasattr(msg, "robot") and role_of_robot(msg.robot) != env.sender:
        raise ProtocolError(f"{env.sender!r} sent a message about robot {msg.robot}")
    return Envelope(env.kind, env.run, env.sender, env.seq, env.t, msg, env.i)


class Freshness:
    """Per (sender, key), the newest (incarnation, seq) received: an envelope that is not newer is
    refused, so a message cannot be played back into the run it came from. A restarted sender
    starts a newer incarnation, so its sequence may begin again at 0."""

    def __init__(self) -> None:
        self._last: dict[tuple[str, str], tuple[int, int]] = {}
        self._lock = threading.Lock()  # callbacks of different subscribers run on their own threads

    def check(self, key: str, env: Envelope) -> None:
        mark = (env.incarnation, env.seq)
        with self._lock:
            last = self._last.get((env.sender, key))
            if last is not None and mark <= last:
                raise ProtocolError(f"{env.sender} #{env.seq} on this key is not newer than #{last[1]} (a replay)")
            self._last[(env.sender, key)] = mark
