"""The layout of a binswarm recording: what `swarm record` writes and tools/recording.py reads.

* one MCAP channel per key expression: topic = the key, message encoding ``msgpack``,
  schemaless (schema id 0), channel metadata ``{"zenoh.key": key, "binswarm.kind": kind}`` with
  kind ``sample`` or ``liveliness``;
* a sample's data is the payload exactly as it travelled (the protocol envelope); a liveliness
  change is ``msgpack({"alive": bool})`` on the token's key;
* log_time = receive time (ns), publish_time = the Zenoh timestamp (ns) or the envelope's ``t``,
  sequence = a per-channel counter; a sample the recorder fetched from its publisher's cache
  (it was published while no recorder ran: a restarted one asks for it) is logged at its
  publish time, the envelope's ``t``, so that it sorts where it was sent;
* samples Zenoh reported missed (a gap in a publisher's sequence that its cache no longer held)
  on topic ``binswarm/<run>/@recorder/missed``, kind ``miss``: ``msgpack({"key": key or "",
  "missed": count})``;
* metadata record ``binswarm.run`` (string values: run, version, command, seed, algorithm, map,
  robots, steps, targets, params (JSON), starts (JSON), nonce (hex: every envelope of the run
  carries it), certificates (JSON, role -> PEM, the CA's as "ca": public keys that check each
  envelope's signature, so readers can tell the run's own messages from spoofs); recordings
  made before secured runs carry ``secret`` instead, the run-wide HMAC key) and the map as
  attachment ``map.map`` (MovingAI text);
* a recorder restarted during the run writes continuation segments ``run.1.mcap``,
  ``run.2.mcap`` ... beside ``run.mcap``; together they are one recording.

It lives in swarm.net, beside the recorder, so that the writer and the readers in tools/ share
one definition and the recorder needs nothing from the layers above it.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import msgpack

MESSAGE_ENCODING = "msgpack"
SCHEMALESS = 0  # the schema id of every channel
RUN_METADATA = "binswarm.run"
EXIT_CANNOT_WRITE = 3  # the recorder's exit code when its file cannot be written: restarting it would not help
MAP_ATTACHMENT = "map.map"
MAP_MEDIA_TYPE = "text/plain"
KIND_SAMPLE = "sample"
KIND_LIVELINESS = "liveliness"
KIND_MISS = "miss"
MISSED_TOPIC = "@recorder/missed"  # under the run's root: not a bus key (no one can publish it)
CHANNEL_KEY = "zenoh.key"
CHANNEL_KIND = "binswarm.kind"


def channel_metadata(key: str, kind: str) -> dict[str, str]:
    """The metadata of the channel that records key expression ``key``."""
    return {CHANNEL_KEY: key, CHANNEL_KIND: kind}


def channel_kind(metadata: Mapping[str, str] | None) -> str:
    """``sample`` or ``liveliness``; a channel without the entry holds samples."""
    return (metadata or {}).get(CHANNEL_KIND, KIND_SAMPLE)


def liveliness_data(alive: bool) -> bytes:
    """The recorded payload of a liveliness token appearing (True) or going (False)."""
    return msgpack.packb({"alive": bool(alive)})


def liveliness_alive(data: bytes) -> bool | None:
    """Whether a recorded liveliness change is a token appearing; None if it does not decode."""
    try:
        doc = msgpack.unpackb(data)
        return bool(doc.get("alive"))
    except Exception:  # msgpack raises several types for garbage; a non-map has no .get
        return None


def miss_data(key: str | None, missed: int) -> bytes:
    """The recorded payload of samples Zenoh reported missed from the publisher of ``key``."""
    return msgpack.packb({"key": key or "", "missed": int(missed)})


def miss_count(data: bytes) -> tuple[str, int] | None:
    """(key, count) of a recorded miss; None if it does not decode."""
    try:
        doc = msgpack.unpackb(data)
        return str(doc.get("key", "")), int(doc["missed"])
    except Exception:  # garbage of any shape
        return None


def segment_path(first: str | Path, index: int) -> Path:
    """Segment ``index`` of the recording that starts at ``first``: ``run.mcap``, ``run.1.mcap`` ..."""
    p = Path(first)
    return p if index == 0 else p.with_name(f"{p.stem}.{index}{p.suffix}")
