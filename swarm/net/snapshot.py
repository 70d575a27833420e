"""What a restarted world resumes from: its state after the last step's sensing, on disk.

The state of the grids and the robots (the size of the map and the swarm) replaces the previous
one every step. What grows with the run (every path, the coverage curve, the steps' timing) is
appended to a journal instead, one record a step, so that a step's save costs the same at step
3000 as at step 30: rewriting all of it every step made the world's save grow with the run
(README, Speed).

Crash consistency: step k's record is appended and flushed before step k's state replaces the
previous one (atomically: written beside it, then renamed). So the journal holds at least the
records up to the state's step. Loading reads those, the latest of a step winning (a world that
resumed at step k appends step k+1's record again), and cuts off a torn last record, so that
later appends stay readable.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, BinaryIO

import msgpack


class SnapshotError(ValueError):
    """The snapshot cannot be resumed from (its journal lacks steps it needs)."""


class Snapshot:
    """A world's state (``path``) and its journal (``path`` with the suffix ``.journal``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.journal = path.with_suffix(".journal")
        self._out: BinaryIO | None = None

    def save(self, state: dict[str, Any], record: dict[str, Any]) -> None:
        """Append ``record`` (it has the step it belongs to as ``"step"``), then replace the state."""
        if self._out is None:
            self._out = open(self.journal, "ab")
        self._out.write(msgpack.packb(record, use_bin_type=True))
        self._out.flush()
        tmp = self.path.with_suffix(".tmp")
        tmp.write_bytes(msgpack.packb(state, use_bin_type=True))
        os.replace(tmp, self.path)

    def load(self) -> tuple[dict[str, Any], list[dict[str, Any]]] | None:
        """(the state, the records of steps 0 to its step); None when nothing was saved."""
        if not self.path.exists():
            return None
        state = msgpack.unpackb(self.path.read_bytes(), raw=False, strict_map_key=False)
        records = self._read_journal()
        steps = range(int(state["step"]) + 1)
        missing = [k for k in steps if k not in records]
        if missing:
            raise SnapshotError(f"{self.journal} lacks the records of steps {missing[:5]}")
        return state, [records[k] for k in steps]

    def _read_journal(self) -> dict[int, dict[str, Any]]:
        records: dict[int, dict[str, Any]] = {}
        if not self.journal.exists():
            return records
        with open(self.journal, "rb") as f:
            unpacker = msgpack.Unpacker(f, raw=False, strict_map_key=False)
            good = 0
            try:
                for record in unpacker:
                    records[int(record["step"])] = record
                    good = unpacker.tell()
            except (ValueError, KeyError, TypeError, msgpack.UnpackException):
                pass  # a torn or garbled record: what follows it cannot be trusted either
        if good < self.journal.stat().st_size:
            os.truncate(self.journal, good)
        return records

    def close(self) -> None:
        if self._out is not None:
            self._out.close()
            self._out = None
