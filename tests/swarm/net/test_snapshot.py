"""The world's snapshot: the state replaced each step, the journal appended; a crash between the two
or in the middle of an append still resumes at the state's step, and later appends stay readable."""

from __future__ import annotations

import msgpack
import pytest
from hypothesis import given, settings, strategies as st

from swarm.net.snapshot import Snapshot, SnapshotError


def state(step: int) -> dict:
    return {"step": step, "grid": bytes([step % 256]) * 64}


def record(step: int, tag: str = "") -> dict:
    return {"step": step, "cells": [[step, step + 1]], "coverage": step / 10, "timing": {"t": tag}}


def saved(path, steps: int) -> Snapshot:
    """A snapshot with steps 0 .. steps-1 saved, closed."""
    snap = Snapshot(path)
    for k in range(steps):
        snap.save(state(k), record(k))
    snap.close()
    return snap


def test_nothing_saved_loads_none(tmp_path):
    assert Snapshot(tmp_path / "world.snapshot").load() is None


@given(steps=st.integers(1, 40))
@settings(max_examples=20, deadline=None)
def test_it_resumes_at_the_last_step_with_every_record(tmp_path_factory, steps):
    path = tmp_path_factory.mktemp("s") / "world.snapshot"
    saved(path, steps)
    doc, records = Snapshot(path).load()
    assert doc == state(steps - 1)
    assert records == [record(k) for k in range(steps)]


def test_a_record_ahead_of_the_state_is_superseded_when_the_step_is_saved_again(tmp_path):
    path = tmp_path / "world.snapshot"
    snap = Snapshot(path)
    for k in range(3):
        snap.save(state(k), record(k))
    snap._out.write(msgpack.packb(record(3, "lost"), use_bin_type=True))  # died before the state
    snap.close()
    doc, records = Snapshot(path).load()
    assert doc["step"] == 2 and len(records) == 3  # the resumed world is at step 2
    resumed = Snapshot(path)
    resumed.save(state(3), record(3, "again"))
    resumed.close()
    _, records = Snapshot(path).load()
    assert records[-1] == record(3, "again")


def test_a_torn_last_record_is_cut_off_and_appends_after_it_read_back(tmp_path):
    path = tmp_path / "world.snapshot"
    snap = saved(path, 3)
    with open(snap.journal, "ab") as f:
        f.write(msgpack.packb(record(3), use_bin_type=True)[:-4])  # killed mid-write
    assert [r["step"] for r in Snapshot(path).load()[1]] == [0, 1, 2]
    again = Snapshot(path)
    again.save(state(3), record(3))
    again.close()
    assert Snapshot(path).load()[1] == [record(k) for k in range(4)]


def test_a_journal_that_lacks_steps_is_an_error(tmp_path):
    path = tmp_path / "world.snapshot"
    saved(path, 3).journal.unlink()
    with pytest.raises(SnapshotError, match="lacks the records of steps"):
        Snapshot(path).load()


def test_a_save_does_not_grow_with_the_run(tmp_path):
    """The state is rewritten, the journal only appended: step k's save writes what step 1's did."""
    path = tmp_path / "world.snapshot"
    snap = Snapshot(path)
    sizes = []
    for k in range(200):
        before = snap.journal.stat().st_size if snap.journal.exists() else 0
        snap.save(state(k), record(k))
        sizes.append((path.stat().st_size, snap.journal.stat().st_size - before))
    snap.close()
    assert max(s for s, _ in sizes) <= min(s for s, _ in sizes) + 8
    assert max(j for _, j in sizes) <= min(j for _, j in sizes) + 8  # the step numbers' bytes
