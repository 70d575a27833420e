"""The recording format (MCAP) and a reader that also copes with killed, truncated files.

Layout written by tools/recorder.py:
* one channel per key expression: topic = the key, message encoding ``msgpack``, schemaless
  (schema id 0), channel metadata ``{"zenoh.key": key, "binswarm.kind": "sample"|"liveliness"}``;
* a sample's data is the payload exactly as it travelled (the protocol envelope); a liveliness
  change is ``msgpack({"alive": bool})`` on the token's key;
* log_time = receive time (ns), publish_time = the Zenoh timestamp (ns) or the envelope's ``t``,
  sequence = per-channel counter;
* metadata ``binswarm.run`` (string values: run, version, command, seed, algorithm, map, robots,
  steps, targets, params (JSON), starts (JSON), secret (hex: the run's signing key, so readers can
  tell the run's own messages from spoofs)) and the map as attachment ``map.map`` (MovingAI text);
* zstd chunks, closed every 0.5 s or 200 messages, so a SIGKILL loses well under a second.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgpack
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from swarm.net import protocol as P
from world.maps import GridMap, parse_map

log = logging.getLogger(__name__)

MESSAGE_ENCODING = "msgpack"
RUN_METADATA = "binswarm.run"
MAP_ATTACHMENT = "map.map"
KIND_SAMPLE = "sample"
KIND_LIVELINESS = "liveliness"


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
    truncated: bool = False
    segments: int = 1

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
        text = self.meta.get("secret", "")
        return bytes.fromhex(text) if text else None

    def envelopes(self) -> Iterator[tuple[Record, P.Envelope]]:
        """Every sample that decodes as a valid protocol message, signature included when the
        run had a secret (others are skipped: garbage, spoofs, foreign runs)."""
        limits, secret = self.limits(), self.secret
        for rec in self.records:
            if rec.kind != KIND_SAMPLE:
                continue
            try:
                yield rec, P.decode(rec.data, self.run, rec.topic, limits, secret=secret)
            except P.ProtocolError:
                continue

    def liveliness(self) -> Iterator[tuple[Record, bool]]:
        for rec in self.records:
            if rec.kind == KIND_LIVELINESS:
                try:
                    yield rec, bool(msgpack.unpackb(rec.data).get("alive"))
                except Exception:
                    continue


def _channel_kind(channel: Any) -> str:
    return (channel.metadata or {}).get("binswarm.kind", KIND_SAMPLE)


def _read_finished(f) -> tuple[list[Record], dict, str | None]:
    reader = make_reader(f)
    records = [Record(ch.topic, _channel_kind(ch), m.log_time, m.publish_time, m.sequence, m.data)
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
    from mcap.records import Attachment, Channel, Message, Metadata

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
                records.append(Record(ch.topic, _channel_kind(ch), r.log_time, r.publish_time, r.sequence, r.data))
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
    path = Path(path)
    out = [path]
    k = 1
    while True:
        nxt = path.with_name(f"{path.stem}.{k}{path.suffix}")
        if not nxt.exists():
            return out
        out.append(nxt)
        k += 1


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
            return Recording(path, records, meta, map_text, False)
        except Exception:
            f.seek(0)
            records, meta, map_text, truncated = _read_stream(f)
            return Recording(path, records, meta, map_text, True)


def read_recording(path: str | Path) -> Recording:
    """One run, read from its file and any continuation segments, in log-time order."""
    parts = [read_one(p) for p in segment_paths(path)]
    first = parts[0]
    for extra in parts[1:]:
        first.records.extend(extra.records)
        for k, v in extra.meta.items():
            first.meta.setdefault(k, v)
        first.map_text = first.map_text or extra.map_text
        first.truncated = first.truncated or extra.truncated
    first.records.sort(key=lambda r: r.log_time)
    first.segments = len(parts)
    return first
