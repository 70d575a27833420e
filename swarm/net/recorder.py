"""`swarm record` (started by `swarm launch`): write every bus sample of a run to MCAP, unchanged.

The recorder is one of zenoh-ext's advanced subscribers. Every publisher of the run keeps its
latest messages in a cache (swarm.net.transport), so a recorder restarted after a crash first
fetches what was published while none ran (its history; the readers take a message that two
segments hold once). A gap in a publisher's sequence that no cache filled is recorded as
missed. Zenoh callbacks only enqueue; one thread owns the MCAP writer (it has no locks). Chunks
are closed every 30 ms -- also while the bus is quiet -- or every 200 messages, so a SIGKILL
loses the last 30 ms of the file, which the caches still hold for the next recorder
(docs/recording.md says why 30 ms).
SIGTERM finishes the file properly (summary and index). The file's layout (channels, metadata,
map attachment) is in swarm/net/recording_format.py.

Two features of zenoh-ext 1.10.2 are left off because they lost data here (docs/recording.md):
late-publisher detection dropped the history of publishers whose live samples came while the
history query was in flight, and heartbeat recovery stopped delivering one publisher's samples
for the rest of a run. Without them, a kill:recorder run lost nothing.
"""

from __future__ import annotations

import json
import logging
import queue
import signal
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext as zext
from mcap.writer import CompressionType, Writer

from swarm import __version__
from swarm.net import protocol as P
from swarm.net.recording_format import (EXIT_CANNOT_WRITE, KIND_LIVELINESS, KIND_MISS, KIND_SAMPLE, MAP_ATTACHMENT,
                                        MAP_MEDIA_TYPE, MESSAGE_ENCODING, MISSED_TOPIC, RUN_METADATA, SCHEMALESS,
                                        channel_metadata, liveliness_data, miss_data)
from swarm.net.credentials import Credentials
from swarm.net.transport import CACHE_MAX, ConnectError, open_session
from world.maps import format_map, load_map

log = logging.getLogger(__name__)

FLUSH_EVERY_S = 0.03
FLUSH_EVERY_MESSAGES = 200
DRAIN_AFTER_DONE_S = 0.3


def ntp64_to_ns(t: int) -> int:
    """Zenoh timestamps are NTP64 (32.32 fixed point seconds since the UNIX epoch)."""
    return (t >> 32) * 1_000_000_000 + (((t & 0xFFFFFFFF) * 1_000_000_000) >> 32)


@dataclass
class Sample:
    key: str
    kind: str
    data: bytes
    publish_ns: int
    log_ns: int


class McapSink:
    """One MCAP file: channels per key, per-channel sequences, periodic flushes."""

    def __init__(self, path: Path, meta: dict[str, str], map_text: str | None) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.file = open(path, "wb")
        self.writer = Writer(self.file, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        self.writer.start(profile="", library=f"binswarm {__version__}")
        self.writer.add_metadata(RUN_METADATA, {k: str(v) for k, v in meta.items()})
        if map_text is not None:
            now = time.time_ns()
            self.writer.add_attachment(now, now, MAP_ATTACHMENT, MAP_MEDIA_TYPE, map_text.encode())
        self.channels: dict[str, int] = {}
        self.sequence: dict[int, int] = {}
        self.count = 0
        self.unflushed = 0
        self.last_flush = time.monotonic()
        self.writer.flush()

    def write(self, s: Sample, sequence: int | None = None) -> None:
        """Append one sample; ``sequence`` keeps a recorded one (recover), else it counts."""
        cid = self.channels.get(s.key)
        if cid is None:
            cid = self.writer.register_channel(s.key, MESSAGE_ENCODING, SCHEMALESS, channel_metadata(s.key, s.kind))
            self.channels[s.key] = cid
            self.sequence[cid] = 0
        seq = self.sequence[cid] if sequence is None else sequence
        self.writer.add_message(cid, log_time=s.log_ns, data=s.data, publish_time=s.publish_ns, sequence=seq)
        self.sequence[cid] = seq + 1
        self.count += 1
        self.unflushed += 1

    def maybe_flush(self) -> None:
        """Close the open chunk every FLUSH_EVERY_S (also when idle) or every 200 messages."""
        if self.unflushed >= FLUSH_EVERY_MESSAGES or time.monotonic() - self.last_flush >= FLUSH_EVERY_S:
            self.writer.flush()
            self.file.flush()
            self.last_flush = time.monotonic()
            self.unflushed = 0

    def finish(self) -> None:
        self.writer.finish()
        self.file.close()


def publish_time(sample: zenoh.Sample, data: bytes) -> int:
    ts = sample.timestamp
    if ts is not None:
        try:
            return ntp64_to_ns(ts.get_time_as_ntp64())
        except Exception:  # an odd timestamp: fall back to the sender's clock
            pass
    try:
        t = P.unpack_envelope(data).get("t")
        return int(t) if isinstance(t, int) and t >= 0 else 0
    except P.ProtocolError:
        return 0


class RecorderProcess:
    """The run's traffic, from the moment :meth:`listen` is called, queued for the sink."""

    def __init__(self, session: zenoh.Session, run: str, nonce: bytes | None = None) -> None:
        self.session, self.run = session, run
        self.nonce = nonce
        self.inbox: "queue.Queue[Sample]" = queue.Queue()
        self.stop = threading.Event()
        self.done_at: float | None = None
        self.handles: list[Any] = []
        self.sources: dict[str, str] = {}  # publisher id -> its key (a miss names only the publisher)
        self.recovered = 0  # samples fetched from publishers' caches
        self.missed = 0  # samples Zenoh reported lost
        self.missed_topic = f"{P.root(run)}/{MISSED_TOPIC}"

    def on_sample(self, sample: zenoh.Sample) -> None:
        """A live sample is logged when it came; one fetched from its publisher's cache -- it has
        no timestamp, which the router stamps on every live one -- when it was published."""
        key = str(sample.key_expr)
        data = sample.payload.to_bytes()
        info = sample.source_info
        if info is not None:
            self.sources[str(info.source_id)] = key
        sent = publish_time(sample, data)
        now = time.time_ns()
        if sample.timestamp is None and 0 < sent <= now:
            self.recovered += 1
            now = sent
        self.inbox.put(Sample(key, KIND_SAMPLE, data, sent, now))

    def on_miss(self, miss: Any) -> None:
        self.missed += miss.nb
        now = time.time_ns()
        key = self.sources.get(str(miss.source))
        log.warning("missed %d samples of %s: no longer in its publisher's cache", miss.nb, key or miss.source)
        self.inbox.put(Sample(self.missed_topic, KIND_MISS, miss_data(key, miss.nb), now, now))

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        now = time.time_ns()
        data = liveliness_data(sample.kind == zenoh.SampleKind.PUT)
        self.inbox.put(Sample(str(sample.key_expr), KIND_LIVELINESS, data, now, now))

    def listen(self) -> None:
        """Subscribe (with the history the caches hold), watch liveliness and declare the recorder
        present (the history is asked for by then); the samples queue until :meth:`run_loop`
        writes them."""
        sub = zext.declare_advanced_subscriber(
            self.session, P.key_all(self.run), self.on_sample, history=zext.HistoryConfig(max_samples=CACHE_MAX))
        self.handles += [sub, sub.sample_miss_listener(self.on_miss)]
        self.handles.append(self.session.liveliness().declare_subscriber(
            P.key_alive_all(self.run), self.on_liveliness, history=True))
        self.handles.append(self.session.liveliness().declare_token(P.key_alive(self.run, "recorder")))

    def is_done(self, s: Sample) -> bool:
        """Whether a sample on the done key is the run's own result, which ends the recording
        (a rogue's garbage or spoof there must not: the recording would stop mid-run)."""
        try:
            P.decode(s.data, self.run, s.key, expect=P.DoneMsg, nonce=self.nonce)
        except P.ProtocolError:
            return False
        return True

    def run_loop(self, sink: McapSink) -> int:
        """Write until the run's result has been drained, or SIGTERM."""
        done_key = P.key_done(self.run)
        while True:
            try:
                s = self.inbox.get(timeout=0.05)
                sink.write(s)
                if s.key == done_key and self.done_at is None and self.is_done(s):
                    self.done_at = time.monotonic()
            except queue.Empty:
                pass
            sink.maybe_flush()
            finished = self.done_at is not None and time.monotonic() - self.done_at > DRAIN_AFTER_DONE_S
            if (self.stop.is_set() or finished) and self.inbox.empty():
                break
        for h in self.handles:
            try:
                h.undeclare()
            except Exception:
                pass
        while not self.inbox.empty():
            sink.write(self.inbox.get_nowait())
        sink.finish()
        log.info("recorded %d messages to %s (%d from publishers' caches, %d missed)", sink.count, sink.path,
                 self.recovered, self.missed)
        return 0


def main(connect: list[str], run: str, out: str, meta_json: str, map_spec: str | None,
         creds: Credentials | None = None) -> int:
    """Join, listen at once (what is published meanwhile queues, or stays in the publishers'
    caches), then open the file and write."""
    meta = json.loads(meta_json) if meta_json else {}
    meta.setdefault("run", run)
    meta.setdefault("version", __version__)
    if creds is not None:  # public material only: what `swarm analyse` checks the signatures with
        meta["certificates"] = json.dumps(creds.certificates())
    try:
        session = open_session("client", connect=connect, creds=creds)
    except ConnectError as e:
        log.error("%s", e)
        return 1
    nonce = bytes.fromhex(meta["nonce"]) if meta.get("nonce") else None
    rec = RecorderProcess(session, run, nonce)
    signal.signal(signal.SIGTERM, lambda *_: rec.stop.set())
    signal.signal(signal.SIGINT, lambda *_: rec.stop.set())
    try:
        rec.listen()
        try:
            sink = McapSink(Path(out), meta, format_map(load_map(map_spec)) if map_spec else None)
        except OSError as e:
            log.error("cannot write the recording %s: %s", out, e.strerror or e)
            return EXIT_CANNOT_WRITE
        return rec.run_loop(sink)
    finally:
        try:
            session.close()
        except Exception:
            pass
