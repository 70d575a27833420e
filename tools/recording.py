"""Reading a binswarm recording, and the one index of it that analyse, export and replay share.

The file layout is defined beside the recorder, in swarm/net/recording_format.py. The reader
also takes a file whose recorder was killed (no footer or index, a torn last chunk: everything
before the tear is read) and a run recorded in several segments (read as one, in log-time order:
a restarted recorder fetches from the publishers' caches what its predecessor may not have
written, so a message that an earlier segment holds is taken once).

:class:`RunIndex` walks the records once. Every sample is decoded and validated (its sender's
signature too when the run was secured: :class:`Provenance`); the valid ones are filed per step -- the step event, the
observations per robot, the tokens per receiving robot, under local decision chains the parts
per (receiving robot, sender), the moves per robot, the state the world served -- and the bus
accounting is kept on the way: records and bytes per key, samples that did not validate, and
per sender the envelope sequence numbers, so gaps and duplicates can be found. It reads every
layout a run may have: the observations in one message from the world (``world/sensed``) or, in
recordings made before that, one per robot (``robot/K/obs``, and ``world/served/obs/K`` for
those the world served); a token robot K handed on to robot J (``robot/K/token/J``; in
recordings before, ``robot/J/token``) or served by a robot that held it (``robot/K/served``); with ``--chains local``, instead of tokens, the part robot K's decision
wrote for robot J, a robot that waited for it (``robot/K/part/J``, swarm.core.chains).
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, TypeVar

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata
from mcap.stream_reader import StreamReader

from swarm.net import protocol as P
from swarm.net.recording_format import (KIND_LIVELINESS, KIND_MISS, KIND_SAMPLE, MAP_ATTACHMENT, RUN_METADATA,
                                        channel_kind, liveliness_alive, miss_count, segment_path)
from world.maps import GridMap, parse_map

log = logging.getLogger(__name__)

M = TypeVar("M")
Cell = tuple[int, int]


class RecordingError(ValueError):
    """Not a readable recording; str() is one line for the user."""


@dataclass(frozen=True)
class Record:
    topic: str
    kind: str
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass
class Recording:
    path: Path
    records: list[Record]
    meta: dict[str, str] = field(default_factory=dict)
    map_text: str | None = None
    truncated: bool = False  # a segment of it is torn (a killed recorder)
    tail_torn: bool = False  # its last segment is: the run's end may be cut inside a step
    segments: int = 1
    refetched: int = 0  # samples a later segment holds again (fetched from a cache), taken once
    _provenance: Provenance | None = field(default=None, repr=False, compare=False)

    @property
    def run(self) -> str:
        return self.meta.get("run", "")

    def grid(self) -> GridMap | None:
        if self.map_text is None:
            return None
        return parse_map(self.map_text, f"{self.path}:{MAP_ATTACHMENT}")

    def params(self) -> dict[str, Any]:
        return json.loads(self.meta.get("params", "{}"))

    def limits(self) -> P.Limits:
        g = self.grid()
        shape = None if g is None else g.obstacles.shape
        robots = int(self.meta["robots"]) if "robots" in self.meta else None
        steps = int(self.meta["steps"]) if "steps" in self.meta else None
        return P.Limits(shape, robots, steps)

    @property
    def secret(self) -> bytes | None:
        """(Recordings made before secured runs) the run-wide HMAC key."""
        text = self.meta.get("secret", "")
        return bytes.fromhex(text) if text else None

    @property
    def provenance(self) -> Provenance:
        if self._provenance is None:
            self._provenance = Provenance.of(self.meta)
        return self._provenance

    def envelopes(self) -> Iterator[tuple[Record, P.Envelope]]:
        """Every sample that decodes as a valid protocol message of the run, signed by its sender
        when the run was secured (others are skipped: garbage, spoofs, foreign runs)."""
        limits, prov = self.limits(), self.provenance
        for rec in self.records:
            if rec.kind != KIND_SAMPLE:
                continue
            try:
                yield rec, prov.decode(rec.data, self.run, rec.topic, limits)
            except P.ProtocolError:
                continue

    def missed(self) -> int:
        """Samples Zenoh reported lost: gaps in a publisher's sequence its cache no longer held."""
        counts = (miss_count(r.data) for r in self.records if r.kind == KIND_MISS)
        return sum(c[1] for c in counts if c is not None)

    def liveliness(self) -> Iterator[tuple[Record, bool]]:
        for rec in self.records:
            if rec.kind == KIND_LIVELINESS:
                alive = liveliness_alive(rec.data)
                if alive is not None:
                    yield rec, alive


# ------------------------------------------------------------------------------ the index

@dataclass(frozen=True)
class Logged(Generic[M]):
    """A valid message as recorded: when the recorder got it and its sender's sequence number."""

    log_time: int
    seq: int
    msg: M


@dataclass
class StepIndex:
    """What the recording holds about one step. Each slot keeps the first copy recorded: a later
    one is a resend (a restarted world announces its step again, a copy served on request)."""

    step: int
    event: Logged[P.StepMsg] | None = None
    observations: dict[int, P.ObservationMsg] = field(default_factory=dict)  # robot -> its observation
    tokens: dict[int, P.TokenMsg] = field(default_factory=dict)               # receiving robot -> token
    token_times: dict[int, int] = field(default_factory=dict)                 # receiving robot -> its token's log time
    parts: dict[tuple[int, int], P.PartMsg] = field(default_factory=dict)     # (to, sender) -> part (local chains)
    moves: dict[int, Logged[P.MoveMsg]] = field(default_factory=dict)         # robot -> its move, as it sent it
    served_moves: dict[int, P.MoveMsg] = field(default_factory=dict)          # robot -> its move, as the world served it
    state: P.StateMsg | None = None  # the state the world served to robots that resynchronised

    def add(self, log_time: int, env: P.Envelope) -> None:
        m = env.msg
        if isinstance(m, P.StepMsg):
            if self.event is None:
                self.event = Logged(log_time, env.seq, m)
        elif isinstance(m, P.SensedMsg):
            for o in m.observations:
                self.observations.setdefault(o.robot, o)
        elif isinstance(m, P.ObservationMsg):
            self.observations.setdefault(m.robot, m)
        elif isinstance(m, P.TokenMsg):
            self.add_token(log_time, m)
        elif isinstance(m, P.PartMsg):
            self.parts.setdefault((m.to, m.robot), m)
        elif isinstance(m, P.HeldMsg):
            if m.token is not None:
                self.add_token(log_time, m.token)
        elif isinstance(m, P.MoveMsg):
            if env.sender == "world":
                self.served_moves.setdefault(m.robot, m)
            else:
                self.moves.setdefault(m.robot, Logged(log_time, env.seq, m))
        elif isinstance(m, P.StateMsg) and self.state is None:
            self.state = m

    def add_token(self, log_time: int, m: P.TokenMsg) -> None:
        if m.to not in self.tokens:
            self.tokens[m.to] = m
            self.token_times[m.to] = log_time


#: the messages that belong to one step (they carry ``step``)
STEP_MESSAGES = (P.StepMsg, P.SensedMsg, P.ObservationMsg, P.TokenMsg, P.PartMsg, P.HeldMsg, P.MoveMsg, P.StateMsg)


@dataclass
class TopicStats:
    """Every record on one key, valid or not (the key order of its JSON form is fixed)."""

    kind: str
    count: int = 0
    bytes: int = 0
    invalid: int = 0  # samples that did not validate

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "count": self.count, "bytes": self.bytes, "invalid": self.invalid}


@dataclass
class RunIndex:
    """A recording filed by step, plus its bus accounting; build it with :meth:`of`."""

    steps: dict[int, StepIndex] = field(default_factory=dict)          # step -> what was recorded of it
    done: Logged[P.DoneMsg] | None = None                               # the first run result
    liveliness: list[tuple[int, str, bool]] = field(default_factory=list)  # (log_time, key, alive)
    topics: dict[str, TopicStats] = field(default_factory=dict)         # key -> its records, in first-seen order
    kinds: Counter[str] = field(default_factory=Counter)                # valid messages per kind
    sender_seqs: dict[str, list[int]] = field(default_factory=dict)     # sender -> seq of each of its envelopes
    unattributed: Counter[str] = field(default_factory=Counter)         # samples of no sender, per reason
    # (sender, incarnation) -> seq -> step, of the valid messages that belong to a step
    step_of_seq: dict[tuple[str, int], dict[int, int]] = field(default_factory=dict)
    first_time: int | None = None                                       # log times of the first and last record
    last_time: int | None = None

    @classmethod
    def of(cls, rec: Recording) -> RunIndex:
        index = cls()
        limits, prov = rec.limits(), rec.provenance
        for r in rec.records:
            index._count(r)
            if r.kind == KIND_SAMPLE:
                index._add_sample(r, rec.run, limits, prov)
            elif r.kind == KIND_LIVELINESS:
                alive = liveliness_alive(r.data)
                if alive is not None:
                    index.liveliness.append((r.log_time, r.topic, alive))
        return index

    def _count(self, r: Record) -> None:
        t = self.topics.setdefault(r.topic, TopicStats(r.kind))
        t.count += 1
        t.bytes += len(r.data)
        self.first_time = r.log_time if self.first_time is None else min(self.first_time, r.log_time)
        self.last_time = r.log_time if self.last_time is None else max(self.last_time, r.log_time)

    def _add_sample(self, r: Record, run: str, limits: P.Limits, prov: Provenance) -> None:
        try:
            env = prov.decode(r.data, run, r.topic, limits)
        except P.ProtocolError:
            self.topics[r.topic].invalid += 1
            self._attribute(sender_of_invalid(r.data, run, prov))
            return
        self.kinds[env.kind] += 1
        self._attribute((env.sender, env.seq))
        if isinstance(env.msg, STEP_MESSAGES):
            self.steps.setdefault(env.msg.step, StepIndex(env.msg.step)).add(r.log_time, env)
            self.step_of_seq.setdefault((env.sender, env.incarnation), {})[env.seq] = env.msg.step
        elif isinstance(env.msg, P.DoneMsg) and self.done is None:
            self.done = Logged(r.log_time, env.seq, env.msg)

    def _attribute(self, sender: tuple[str, int] | str) -> None:
        if isinstance(sender, str):
            self.unattributed[sender] += 1
        else:
            self.sender_seqs.setdefault(sender[0], []).append(sender[1])

    def events(self) -> dict[int, Logged[P.StepMsg]]:
        """Step -> its step event, for the steps whose event was recorded."""
        return {k: s.event for k, s in self.steps.items() if s.event is not None}

    def incomplete_steps(self) -> set[int]:
        """Steps a message of which may be missing: where a sender's sequence has a hole, every
        step from that of the message before the hole to that of the message after it. Only the
        messages of a step are numbered here: a sender's others (the world's done, the supervisor's
        end) come after all of its steps, so they leave no hole."""
        out: set[int] = set()
        for steps in self.step_of_seq.values():
            seqs = sorted(steps)
            for a, b in zip(seqs, seqs[1:]):
                if b > a + 1:
                    out.update(range(min(steps[a], steps[b]), max(steps[a], steps[b]) + 1))
        return out


def sender_of_invalid(data: bytes, run: str, prov: Provenance) -> tuple[str, int] | str:
    """(sender, seq) of a sample that did not validate but is still an envelope of the run (signed
    by its sender, when the run was secured), else why it counts for no sender. Read from the raw
    envelope, so that an invalid message of a sender still shows in its sequence."""
    try:
        raw = P.unpack_envelope(data)
    except P.ProtocolError:
        return "not_an_envelope"
    if raw.get("run") != run or (prov.nonce is not None and raw.get("n") != prov.nonce):
        return "foreign_run"
    sender, seq = raw.get("sender"), raw.get("seq")
    if not prov.authentic(data, raw, sender):
        return "unsigned_or_forged"
    if not isinstance(sender, str) or isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        return "no_sender_or_seq"
    return sender, seq


@dataclass
class Provenance:
    """How a recording tells the run's own messages from anyone else's.

    A secured run's metadata carries its nonce and every process's certificate (public): a message
    is the run's if it carries the nonce and its signature checks out against the certificate of
    the sender it names, which the run's CA issued for that name. A run recorded before secured
    runs carries the run-wide HMAC secret instead; an insecure run carries only the nonce."""

    nonce: bytes | None = None
    secret: bytes | None = None
    keys: dict[str, Any] | None = None  # sender -> its EnvelopeVerifier; None: signatures not required
    refused: dict[str, str] = field(default_factory=dict)  # role -> why its certificate was not taken

    @classmethod
    def of(cls, meta: dict[str, str]) -> Provenance:
        nonce = bytes.fromhex(meta["nonce"]) if meta.get("nonce") else None
        secret = bytes.fromhex(meta["secret"]) if meta.get("secret") else None
        if not meta.get("certificates"):
            return cls(nonce, secret)
        from swarm.net.credentials import Authority, CredentialError, load_cert, verifier

        pems = json.loads(meta["certificates"])
        keys, refused = {}, {}
        try:
            ca = Authority(load_cert(pems.pop("ca").encode(), "the CA certificate"), None)
        except (KeyError, CredentialError) as e:
            return cls(nonce, secret, {}, {"ca": str(e) or "no CA certificate"})
        for role, pem in pems.items():
            try:
                cert = load_cert(pem.encode(), f"certificate of {role}")
                ca.check(cert, role)
                keys[role] = verifier(cert)
            except CredentialError as e:
                refused[role] = str(e)
        return cls(nonce, secret, keys, refused)

    @property
    def signed(self) -> bool:
        """Whether every message of the run must carry its sender's signature."""
        return self.keys is not None

    def decode(self, data: bytes, run: str, topic: str, limits: P.Limits) -> P.Envelope:
        env = P.decode(data, run, topic, limits, secret=self.secret, nonce=self.nonce)
        if self.keys is not None and not self._signed_by(data, env.sender):
            raise P.ProtocolError(f"not signed with the certificate of {env.sender}")
        return env

    def authentic(self, data: bytes, raw: dict, sender: object) -> bool:
        """Whether an envelope (raw: unpacked) is its sender's, as far as this run can tell."""
        if self.secret is not None:
            try:
                P.check_mac(dict(raw), self.secret)  # check_mac takes the MAC out of the dict it is given
            except P.ProtocolError:
                return False
        return self.keys is None or (isinstance(sender, str) and self._signed_by(data, sender))

    def _signed_by(self, data: bytes, sender: str) -> bool:
        key = self.keys.get(sender) if self.keys is not None else None
        return key is not None and P.verify_signature(data, key)


# ------------------------------------------------------------------------------ where the robots were

def inside_of(shape: tuple[int, ...]) -> Callable[[Any], bool]:
    h, w = int(shape[0]), int(shape[1])
    return lambda c: 0 <= c[0] < h and 0 <= c[1] < w


def run_result(done: P.DoneMsg | None) -> dict | None:
    """The result a finished run published, if it did."""
    return done.result if done is not None and done.ok and done.result else None


def cells_or_none(v: Any, inside: Callable[[Any], bool]) -> list[Cell] | None:
    """A list of on-map [row, col] cells from untrusted JSON, or None if it is anything else."""
    if not isinstance(v, list):
        return None
    out = []
    for c in v:
        if not (isinstance(c, list) and len(c) == 2 and all(isinstance(x, int) and not isinstance(x, bool) for x in c)):
            return None
        if not inside(c):
            return None
        out.append((c[0], c[1]))
    return out


def trusted_result(result: dict | None, shape: tuple[int, ...], n: int) -> tuple[list | None, list | None]:
    """The run result's paths and targets, only where they are well-formed (the DoneMsg schema
    checks no more than "a map"): a malformed result is ignored, never a traceback."""
    if not result:
        return None, None
    inside = inside_of(shape)
    robots = result.get("robots")
    paths = None
    if isinstance(robots, list) and len(robots) == n and all(isinstance(r, dict) for r in robots):
        paths = [cells_or_none(r.get("path"), inside) for r in robots]
        paths = None if any(p is None for p in paths) else paths
    return paths, cells_or_none(result.get("targets"), inside)


@dataclass
class Track:
    """Where the robots were at steps 0 .. steps and who was alive then."""

    positions: list[list[Cell]]
    alive: list[list[bool]]
    filled: list[int] = field(default_factory=list)  # steps without an event, rebuilt from other records

    @property
    def steps(self) -> int:
        return len(self.positions) - 1


def track_of(events: dict[int, Logged[P.StepMsg]], index: RunIndex, n: int, result_paths: list | None,
           inside: Callable[[Any], bool]) -> Track:
    """Each step's positions from its step event, else from that step's observations, else from
    the run result; a robot that is away keeps its cell. Ends where nothing says where a robot was."""
    track = Track([], [])
    for k in range(max(events) + 1):
        ev = events.get(k)
        if ev is not None:
            track.positions.append([tuple(p) for p in ev.msg.positions])
            track.alive.append(list(ev.msg.alive))
            continue
        prev_alive = track.alive[-1] if track.alive else [True] * n
        observed = index.steps[k].observations if k in index.steps else {}
        row: list[Cell | None] = []
        for i in range(n):
            o = observed.get(i)
            if o is not None and inside(o.cell):
                row.append(o.cell)
            elif result_paths is not None and k < len(result_paths[i]):
                row.append(tuple(result_paths[i][k]))
            elif not prev_alive[i]:
                row.append(track.positions[-1][i])
            else:
                row.append(None)
        if any(c is None for c in row):
            break  # nothing in the recording says where the robots were: stop here
        track.positions.append(row)  # type: ignore[arg-type]
        track.alive.append(prev_alive)
        track.filled.append(k)
    return track


# ------------------------------------------------------------------------------ reading

def _read_finished(f) -> tuple[list[Record], dict, str | None]:
    reader = make_reader(f)
    records = [Record(ch.topic, channel_kind(ch.metadata), m.log_time, m.publish_time, m.sequence, m.data)
               for _, ch, m in reader.iter_messages(log_time_order=True)]
    meta: dict[str, str] = {}
    for m in reader.iter_metadata():
        if m.name == RUN_METADATA:
            meta.update(m.metadata)
    map_text = None
    for a in reader.iter_attachments():
        if a.name == MAP_ATTACHMENT:
            map_text = a.data.decode()
    return records, meta, map_text


def _read_stream(f) -> tuple[list[Record], dict, str | None, bool]:
    """Everything up to a torn record (a killed writer leaves no footer or index)."""
    channels: dict[int, Any] = {}
    records: list[Record] = []
    meta: dict[str, str] = {}
    map_text = None
    truncated = False
    try:
        for r in StreamReader(f, record_size_limit=1 << 30).records:
            if isinstance(r, Channel):
                channels[r.id] = r
            elif isinstance(r, Message) and r.channel_id in channels:
                ch = channels[r.channel_id]
                records.append(Record(ch.topic, channel_kind(ch.metadata), r.log_time, r.publish_time, r.sequence,
                                      r.data))
            elif isinstance(r, Metadata) and r.name == RUN_METADATA:
                meta.update(r.metadata)
            elif isinstance(r, Attachment) and r.name == MAP_ATTACHMENT:
                map_text = r.data.decode()
    except Exception as e:  # the stream reader raises assorted errors (EOF, struct, CRC) for a torn tail
        log.info("recording ends in a torn record: %s", type(e).__name__)
        truncated = True
    records.sort(key=lambda r: r.log_time)
    return records, meta, map_text, truncated


def segment_paths(path: str | Path) -> list[Path]:
    """A recording and its continuation segments (``run.mcap``, ``run.1.mcap``, ``run.2.mcap`` …)."""
    out = [Path(path)]
    while (nxt := segment_path(path, len(out))).exists():
        out.append(nxt)
    return out


def read_one(path: Path) -> Recording:
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    with open(path, "rb") as f:
        head = f.read(8)
        if head[:5] != b"\x89MCAP":
            raise RecordingError(f"{path}: not an MCAP file")
        f.seek(0)
        try:
            records, meta, map_text = _read_finished(f)
            return Recording(path, records, meta, map_text, False, False)
        except Exception:
            f.seek(0)
            records, meta, map_text, truncated = _read_stream(f)
            return Recording(path, records, meta, map_text, True, True)


def read_recording(path: str | Path) -> Recording:
    """One run, read from its file and any continuation segments, in log-time order; a sample a
    later segment holds again (the same bytes on the same key) is taken once."""
    parts = [read_one(p) for p in segment_paths(path)]
    first = parts[0]
    seen = {(r.topic, r.data) for r in first.records if r.kind == KIND_SAMPLE}
    for extra in parts[1:]:
        for r in extra.records:
            if r.kind == KIND_SAMPLE:
                if (r.topic, r.data) in seen:
                    first.refetched += 1
                    continue
                seen.add((r.topic, r.data))
            first.records.append(r)
        for k, v in extra.meta.items():
            first.meta.setdefault(k, v)
        first.map_text = first.map_text or extra.map_text
        first.truncated = first.truncated or extra.truncated
    first.records.sort(key=lambda r: r.log_time)
    first.segments = len(parts)
    first.tail_torn = parts[-1].truncated
    return first


def step_ranges(steps: list[int]) -> str:
    """[3, 4, 5, 9] -> '3-5, 9'."""
    out, start = [], steps[0]
    for a, b in zip(steps, steps[1:] + [None]):
        if b != a + 1:
            out.append(f"{start}-{a}" if a > start else f"{a}")
            start = b
    return ", ".join(out)


def run_state(truncated_file: bool, finished: bool) -> str:
    """What `analyse` and `recover` call a recording: "finished", or TRUNCATED, with why (the
    file torn, or the run's final step never recorded)."""
    if truncated_file:
        return "TRUNCATED (torn file)"
    return "finished" if finished else "TRUNCATED (no final step)"
