"""`swarm recover FILE OUT`: rewrite a truncated recording (a killed recorder) into a finished,
indexed MCAP file with the same channels, messages, sequences, metadata and map."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from swarm.net.recorder import McapSink, Sample
from tools.recording import read_one


@dataclass(frozen=True)
class Recovered:
    messages: int
    was_truncated: bool


def recover(src: str | Path, out: str | Path) -> Recovered:
    src, out = Path(src), Path(out)
    if src.resolve() == out.resolve():
        raise ValueError("OUT must be a different file from FILE")
    rec = read_one(src)
    sink = McapSink(out, rec.meta, rec.map_text)
    for r in rec.records:
        sink.write(Sample(r.topic, r.kind, r.data, r.publish_time, r.log_time), sequence=r.sequence)
    sink.finish()
    return Recovered(len(rec.records), rec.truncated)
