"""`swarm analyse`: a recording alone gives back the run's numbers, and its gaps."""

import json
from collections import Counter
from pathlib import Path

import msgpack
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from swarm.net import protocol as P
from swarm.net.credentials import Credentials
from swarm.net.recording_format import (KIND_LIVELINESS, MAP_ATTACHMENT, MESSAGE_ENCODING, RUN_METADATA,
                                        channel_metadata)
from swarm.cli import build_parser
from tools import analyse
from tools.export import plan_extras
from tools.recording import RunIndex, read_recording

PNG = b"\x89PNG\r\n\x1a\n"


def run_analyse(*argv: str) -> int:
    return analyse.run(build_parser().parse_args(["analyse", *argv]))


def rewrite(src, dst, keep=lambda i, r: True, extra=(), chunk_size=1 << 20, data=None, meta=None):
    """Copy a recording with the recorder's layout, dropping records (``keep``), adding some
    (``extra``), changing payloads (``data(record) -> bytes``) or the metadata (``meta(dict)``)."""
    rec = read_recording(src)
    with open(dst, "wb") as f:
        w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(profile="", library="test")
        w.add_metadata(RUN_METADATA, meta(dict(rec.meta)) if meta else rec.meta)
        if rec.map_text is not None:
            w.add_attachment(0, 0, MAP_ATTACHMENT, "text/plain", rec.map_text.encode())
        channels: dict[str, int] = {}
        for i, r in enumerate([*rec.records, *extra]):
            if not keep(i, r):
                continue
            if r.topic not in channels:
                channels[r.topic] = w.register_channel(r.topic, MESSAGE_ENCODING, 0, channel_metadata(r.topic, r.kind))
            w.add_message(channels[r.topic], log_time=r.log_time, data=data(r) if data else r.data,
                          publish_time=r.publish_time, sequence=r.sequence)
        w.finish()
    return dst


def envelope(r) -> dict:
    return msgpack.unpackb(r.data, raw=False)


@pytest.fixture(scope="module")
def analysed(recorded_run, tmp_path_factory):
    path, result = recorded_run
    out = tmp_path_factory.mktemp("analyse") / "analysis.json"
    assert run_analyse(str(path), "--json", str(out)) == 0
    return json.loads(out.read_text()), result


def test_json_recomputes_the_run_result(analysed):
    doc, result = analysed
    assert doc["format"] == "binswarm.analysis/1"
    assert doc["steps"] == 30 == result["steps"]
    assert doc["coverage"] == result["coverage"]  # float for float
    assert [r["path"] for r in doc["robots"]] == [r["path"] for r in result["robots"]]
    assert doc["targets_found"] == result["targets_found"] and doc["targets"] == result["targets"]
    assert doc["cov"] == result["coverage"][-1]
    assert doc["suc"] == result["targets_found"] / len(result["targets"])
    assert doc["map"] == result["map"] and doc["algorithm"] == result["algorithm"] == "proposed"
    assert doc["seed"] == result["seed"] == 5
    assert doc["truncated"] is False and doc["finished"] is True
    assert all(doc["checks"].values()), doc["checks"]
    assert 0 < doc["free_cov"] <= 1 and len(doc["free_coverage"]) == 31
    assert set(doc["steps_to"]) >= {"95", "99", "100"}
    for r in doc["robots"]:
        assert r["distance"] > 0 and r["turns"] >= 0 and 0 <= r["revisit"] <= 1 and "died_at" not in r


def test_every_sender_is_complete(analysed):
    doc, _ = analysed
    assert set(doc["senders"]) == {"world", "robot0", "robot1", "robot2", "robot3"}
    for sender, s in doc["senders"].items():
        assert (s["gaps"], s["duplicates"]) == (0, 0), (sender, s)
    assert doc["gaps"] == 0 and doc["duplicates"] == 0


def test_message_counts(analysed):
    doc, _ = analysed
    kinds = doc["message_kinds"]
    assert kinds["move"] == 4 * 30 and kinds["sensed"] == 30 and kinds["step"] == 31 and kinds["done"] == 1
    msgs = doc["messages"]
    run = doc["run"]
    for i in range(4):
        assert msgs[P.key_move(run, i)]["count"] == 30 and P.key_obs(run, i) not in msgs
    assert msgs[P.key_step(run)]["count"] == 31 and msgs[P.key_sensed(run)]["count"] == 30
    assert all(m["bytes"] > 0 and m["invalid"] == 0 for m in msgs.values())
    totals = doc["message_totals"]
    assert totals["count"] == sum(kinds.values()) and totals["invalid"] == 0
    # 31 steps, 30 observation digests, done, and the state at steps 0 and 25 (keyframes)
    assert doc["senders"]["world"]["count"] == 64 and kinds["state"] == 2


def test_timing(analysed):
    doc, _ = analysed
    t = doc["timing"]
    for key in ("sense", "exchange", "token", "decide", "step_to_last_move_ms", "step_to_next_step_ms"):
        assert len(t[key]) == 30 and all(x is not None and x >= 0 for x in t[key]), key
        assert t["median"][key] is not None
    # the last move of a step comes before the next step event
    assert all(a <= b for a, b in zip(t["step_to_last_move_ms"], t["step_to_next_step_ms"]))


def test_plots_and_compare_with_itself(recorded_run, tmp_path, capsys):
    path, result = recorded_run
    plots = tmp_path / "plots"
    out = tmp_path / "a.json"
    assert run_analyse(str(path), "--plots", str(plots), "--at", "5,30", "--compare", str(path), "--json", str(out)) == 0
    names = {"trajectories.png", "coverage.png", "bin_step5.png", "bin_step30.png", "latency.png",
             "compare_coverage.png", "compare_trajectories.png"}
    assert {p.name for p in plots.iterdir()} == names
    for name in names:
        assert (plots / name).read_bytes()[:8] == PNG, name
    text = capsys.readouterr().out
    cov = f"{100 * result['coverage'][-1]:.2f} %"
    row = next(line for line in text.splitlines() if line.startswith("Cov "))
    assert row.count(cov) == 2  # both columns
    assert "0 gaps, 0 duplicates" in text
    doc = json.loads(out.read_text())
    assert doc["compare"]["coverage"] == doc["coverage"]


def test_default_heatmap_steps(recorded_run, tmp_path):
    path, _ = recorded_run
    a = analyse.analyse_file(path)
    assert analyse.default_at(a.steps) == [10, 30]


def torn_in_last_chunk(src: Path, dst: Path) -> Path:
    """A copy of the recording ``src`` cut in the middle of the chunk that holds its final step
    event (a recorder killed while it wrote it; it closes a chunk every 0.1 s or 200 messages)."""
    final = max(r.log_time for r, env in read_recording(src).envelopes()
                if isinstance(env.msg, P.StepMsg) and env.msg.final)
    with open(src, "rb") as f:
        chunk = next(c for c in make_reader(f).get_summary().chunk_indexes
                     if c.message_start_time <= final <= c.message_end_time)
    dst.write_bytes(src.read_bytes()[: chunk.chunk_start_offset + chunk.chunk_length // 2])
    return dst


def test_truncated_copy_gives_a_prefix(recorded_run, tmp_path):
    path, result = recorded_run
    cut = torn_in_last_chunk(path, tmp_path / "cut.mcap")
    # the same, from a copy in small chunks, cut at several points (a killed recorder that flushed often)
    small = rewrite(path, tmp_path / "small.mcap", chunk_size=8 << 10)
    cuts = [cut]
    for frac in (0.3, 0.6, 0.9):
        p = tmp_path / f"small-{frac}.mcap"
        p.write_bytes(small.read_bytes()[: int(frac * small.stat().st_size)])
        cuts.append(p)
    seen_steps = []
    for p in cuts:
        out = p.with_suffix(".json")
        assert run_analyse(str(p), "--json", str(out)) == 0, p
        doc = json.loads(out.read_text())
        k = doc["steps"]
        assert doc["truncated"] is True and 0 <= k < 30
        assert doc["coverage"] == result["coverage"][: k + 1]
        assert [r["path"] for r in doc["robots"]] == [r["path"][: k + 1] for r in result["robots"]]
        assert doc["gaps"] == 0 and doc["duplicates"] == 0
        assert doc["targets_found"] <= result["targets_found"]
        seen_steps.append(k)
    assert seen_steps[1:] == sorted(seen_steps[1:]) and seen_steps[-1] > seen_steps[1]


def test_a_dropped_message_is_one_gap(recorded_run, tmp_path, capsys):
    path, result = recorded_run
    rec = read_recording(path)
    key = P.key_move(rec.run, 2)
    idx = next(i for i, r in enumerate(rec.records) if r.topic == key and envelope(r)["body"]["step"] == 10)
    dropped_seq = envelope(rec.records[idx])["seq"]
    gap = rewrite(path, tmp_path / "gap.mcap", keep=lambda i, r: i != idx)
    out = tmp_path / "gap.json"
    assert run_analyse(str(gap), "--json", str(out)) == 0
    doc = json.loads(out.read_text())
    s = doc["senders"]["robot2"]
    assert (s["gaps"], s["missing"], s["duplicates"]) == (1, [dropped_seq], 0)
    assert all(v["gaps"] == 0 for k, v in doc["senders"].items() if k != "robot2")
    assert doc["messages"][key]["count"] == 29
    assert doc["coverage"] == result["coverage"]  # the paths come from the step events
    assert "1 gaps" in capsys.readouterr().out


def test_a_repeated_message_is_one_duplicate(recorded_run, tmp_path):
    path, _ = recorded_run
    rec = read_recording(path)
    move = next(r for r in rec.records if r.topic == P.key_move(rec.run, 1))
    dup = rewrite(path, tmp_path / "dup.mcap", extra=[move])
    doc = analyse.analyse_file(dup).doc
    assert doc["senders"]["robot1"]["duplicates"] == 1 and doc["senders"]["robot1"]["gaps"] == 0
    assert doc["duplicates"] == 1 and doc["gaps"] == 0


def test_invalid_records_are_counted(recorded_run, tmp_path):
    path, _ = recorded_run
    rec = read_recording(path)
    move = next(r for r in rec.records if r.topic == P.key_move(rec.run, 0))
    first = envelope(move)
    enc = P.Encoder(rec.run, "robot0", signer=Credentials.of(path.parent / "creds", "robot0").signer(),
                    nonce=first["n"], incarnation=first["i"])
    enc.seq = 10_000
    # fails validation (off the map), but it is robot0's envelope (signed with its key)
    bad = type(move)(move.topic, move.kind, move.log_time + 1, move.publish_time, move.sequence,
                     enc.encode(P.MoveMsg(0, 3, (999, 999), [], {})))
    garbage = type(move)(move.topic, move.kind, move.log_time + 2, move.publish_time, move.sequence, b"\xc1junk")
    doc = analyse.analyse_file(rewrite(path, tmp_path / "bad.mcap", extra=[bad, garbage])).doc
    assert doc["messages"][move.topic]["count"] == 32 and doc["messages"][move.topic]["invalid"] == 2
    assert doc["message_totals"]["unattributed"] == {"not_an_envelope": 1}
    assert doc["senders"]["robot0"]["last_seq"] == 10_000  # an invalid-but-ours message counts ...
    assert doc["senders"]["robot0"]["gaps"] > 0  # ... and leaves everything between as missing
    assert doc["message_kinds"]["move"] == 120  # but never as a move


def test_user_mistakes_are_one_line(recorded_run, tmp_path, capsys):
    path, _ = recorded_run
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(path.read_bytes()[:2000])
    cases = [
        (str(tmp_path / "missing.mcap"),),
        (str(garbage),),
        (str(empty),),
        (str(path), "--at", "3,x"),
        (str(path), "--at", "-1"),
        (str(path), "--at", "31", "--plots", str(tmp_path / "p")),
        (str(path), "--compare", str(tmp_path / "missing2.mcap")),
    ]
    for argv in cases:
        assert run_analyse(*argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("swarm analyse: error: "), (argv, err)
        assert "Traceback" not in err


def test_forged_envelopes_do_not_count_against_a_sender(recorded_run, tmp_path):
    path, _ = recorded_run
    rec = read_recording(path)
    assert rec.provenance.signed  # a secured run: an envelope is its sender's only with its signature
    move = next(r for r in rec.records if r.topic == P.key_move(rec.run, 0))
    env = envelope(move)
    env.pop("sig")
    env["seq"] = 3  # would be a duplicate if it counted
    forged = type(move)(move.topic, move.kind, move.log_time + 1, move.publish_time, move.sequence,
                        msgpack.packb(env, use_bin_type=True))
    doc = analyse.analyse_file(rewrite(path, tmp_path / "forged.mcap", extra=[forged])).doc
    assert doc["message_totals"]["unattributed"] == {"unsigned_or_forged": 1}
    assert doc["senders"]["robot0"]["duplicates"] == 0 and doc["messages"][move.topic]["invalid"] == 1


def test_a_robot_marked_dead_stops_its_path(recorded_run, tmp_path):
    path, result = recorded_run
    run = read_recording(path).run

    def dead_from_20(r):
        if r.topic != P.key_step(run):
            return r.data
        env = envelope(r)
        env.pop("sig", None)  # re-written by hand: the copy drops the certificates below
        if env["body"]["step"] >= 20:
            env["body"]["alive"][3] = False
        return msgpack.packb(env, use_bin_type=True)

    def unsigned(meta):
        meta.pop("certificates", None)
        return meta

    doc = analyse.analyse_file(rewrite(path, tmp_path / "dead.mcap", data=dead_from_20, meta=unsigned)).doc
    assert doc["steps"] == 30
    r3 = doc["robots"][3]
    assert r3["died_at"] == 19 and r3["path"] == result["robots"][3]["path"][:20]
    assert all("died_at" not in r for r in doc["robots"][:3])
    assert len(doc["coverage"]) == 31 and doc["coverage"][:20] == result["coverage"][:20]


# ------------------------------------------------------------------------------ the shared index

def test_the_index_holds_what_analyse_export_and_replay_read(recorded_run):
    path, result = recorded_run
    rec = read_recording(path)
    index = RunIndex.of(rec)
    events = index.events()
    assert sorted(events) == list(range(31)) and events[30].msg.final
    assert all(e.msg.step == k for k, e in events.items())
    cells = 20 * 20
    for k in range(30):  # per step: the event, and every robot's observation, token and move
        s = index.steps[k]
        assert set(s.observations) == set(s.moves) == {0, 1, 2, 3}
        assert all(o.step == k and o.robot == i for i, o in s.observations.items())
        assert all(m.msg.step == k and m.msg.robot == i and m.log_time >= s.event.log_time
                   for i, m in s.moves.items())
        order = [t.order for t in s.tokens.values()]
        assert len(s.tokens) == 3 and set(s.tokens) == set(order[0][1:])  # all but the first get one
        assert all(len(t.vbin_q) == cells * 8 for t in s.tokens.values())
    assert index.done is not None and index.done.msg.result == result and index.done.log_time >= events[30].log_time
    joined = {key.rsplit("/", 1)[-1] for _, key, alive in index.liveliness if alive}
    assert {"world", "recorder", "robot0", "robot1", "robot2", "robot3"} <= joined
    # the accounting: every record once, every valid envelope once for its sender
    envelopes = list(rec.envelopes())
    assert sum(t.count for t in index.topics.values()) == len(rec.records)
    assert sum(t.count for t in index.topics.values() if t.kind == KIND_LIVELINESS) == len(index.liveliness)
    assert (index.first_time, index.last_time) == (rec.records[0].log_time, rec.records[-1].log_time)
    assert index.kinds == Counter(e.kind for _, e in envelopes) and not index.unattributed
    for sender, seqs in index.sender_seqs.items():
        assert sorted(seqs) == sorted(e.seq for _, e in envelopes if e.sender == sender) == list(range(len(seqs)))
    assert plan_extras(index) == {}  # a proposed run's tokens carry no binswarm plan


def test_the_index_keeps_the_first_copy(recorded_run, tmp_path):
    """A resent message (a restarted world announces its step again) does not replace the first:
    the timing is measured from it, and replay checks the decisions made on it."""
    path, _ = recorded_run
    rec = read_recording(path)
    step = next(r for r in rec.records if r.topic == P.key_step(rec.run) and envelope(r)["body"]["step"] == 4)
    again = type(step)(step.topic, step.kind, step.log_time + 10**9, step.publish_time, step.sequence, step.data)
    index = RunIndex.of(read_recording(rewrite(path, tmp_path / "again.mcap", extra=[again])))
    assert index.steps[4].event.log_time == step.log_time
    assert index.kinds["step"] == 32 and index.topics[step.topic].count == 32


def test_a_binswarm_index_has_the_plans():
    index = RunIndex.of(read_recording(DATA / "binswarm.mcap"))
    plans = plan_extras(index)
    assert len(plans) == 20 and all(k in index.steps for k in plans)
    assert all(t.vbin_q is None for s in index.steps.values() for t in s.tokens.values())


# ------------------------------------------------------------------------------ pinned analyses

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", ["proposed", "binswarm", "segments"])
def test_the_analysis_of_a_pinned_recording_is_byte_identical(name, tmp_path, monkeypatch, capsys):
    """tests/tools/data holds three recordings (a proposed run, a binswarm run, a run in two
    segments whose recorder was killed) and the JSON analyse wrote of each: a change to the
    recording tools must leave it byte for byte the same, or say why it changes it."""
    monkeypatch.chdir(DATA)  # the JSON names the file as given
    out = tmp_path / "analysis.json"
    assert run_analyse(f"{name}.mcap", "--json", str(out)) == 0
    assert out.read_bytes() == (DATA / f"{name}.analysis.json").read_bytes()


# ------------------------------------------------------------------------------ what the plots show

@pytest.fixture(scope="module")
def pinned():
    """The pinned proposed run (3 robots, 20 steps) and the binswarm one, analysed."""
    return analyse.analyse_file(DATA / "proposed.mcap"), analyse.analyse_file(DATA / "binswarm.mcap")


def drawn(fig):
    """``fig`` rendered as :func:`tools.plots.save` renders it, and its legends (axes legends,
    those kept beside them, figure legends)."""
    from tools.plots import settle

    settle(fig)
    fig.canvas.draw()
    return [c for ax in fig.axes for c in ax.get_children() if type(c).__name__ == "Legend"] + list(fig.legends)


def legend_texts(legends) -> list[str]:
    return [t.get_text() for leg in legends for t in leg.get_texts()]


def assert_inside(fig, legends) -> None:
    box = fig.bbox
    for leg in legends:
        e = leg.get_window_extent()
        assert box.x0 <= e.x0 and e.x1 <= box.x1 and box.y0 <= e.y0 and e.y1 <= box.y1, (leg, e, box)


def assert_integer_ticks(ax, axes: str = "xy") -> None:
    for name in axes:
        ticks = getattr(ax, f"get_{name}ticks")()
        lo, hi = sorted(getattr(ax, f"get_{name}lim")())
        shown = [t for t in ticks if lo <= t <= hi]
        assert len(shown) >= 3 and all(float(t).is_integer() for t in shown), (name, shown)


def close(fig) -> None:
    from tools.plots import pyplot

    pyplot().close(fig)


def test_trajectory_legend_is_inside_the_figure(pinned):
    a, _ = pinned
    fig = analyse.trajectories_figure(a)
    legends = drawn(fig)
    texts = legend_texts(legends)
    assert {"robot 0", "robot 1", "robot 2", "start (step 0)", "end (step 20)"} <= set(texts), texts
    assert f"targets found ({a.doc['targets_found']}/60)" in texts
    assert f"targets missed ({60 - a.doc['targets_found']}/60)" in texts
    assert_inside(fig, legends)
    assert_integer_ticks(fig.axes[0])
    close(fig)


def test_bin_heatmap_has_labels_ticks_colorbar_and_robots(pinned):
    a, _ = pinned
    fig = analyse.bin_figure(a, 5, np.zeros(a.obstacles.shape), -0.5, 0.4)
    legends = drawn(fig)
    (ax,) = fig.axes
    (cbar,) = ax.child_axes  # the colorbar, an inset exactly as tall as the map
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("col", "row")
    assert_integer_ticks(ax)
    assert cbar.get_ylabel().startswith("BIN activity Q")
    robots = [ln for ln in ax.get_lines() if ln.get_label().startswith("robot ")]
    assert [ln.get_label() for ln in robots] == ["robot 0", "robot 1", "robot 2"]
    assert all(ln.get_markeredgecolor() == "w" for ln in robots)
    assert [(int(ln.get_ydata()[0]), int(ln.get_xdata()[0])) for ln in robots] == [tuple(p[5]) for p in a.paths]
    texts = legend_texts(legends)
    assert {"robot 0", "robot 1", "robot 2"} <= set(texts) and any(t.startswith("obstacle, never sensed") for t in texts)
    assert_inside(fig, legends)
    close(fig)


def test_coverage_levels_are_named(pinned):
    _, b = pinned
    fig = analyse.coverage_figure(b)
    texts = legend_texts(drawn(fig))
    st = b.doc["steps_to"]
    for level in (95, 99, 100):
        when = "not reached" if st[str(level)] is None else f"step {st[str(level)]}"
        assert f"{level} % of free cells: {when}" in texts, texts
    assert_integer_ticks(fig.axes[0], "x")
    close(fig)


def test_compare_trajectories_has_legends(pinned):
    a, b = pinned
    fig = analyse.compare_trajectories_figure(a, b)
    legends = drawn(fig)
    texts = legend_texts(legends)
    assert texts.count("start (step 0)") == 2 and texts.count("robot 0") == 1  # as many robots: one robot legend
    assert f"targets found ({b.doc['targets_found']}/60)" in texts
    assert_inside(fig, legends)
    close(fig)


def test_summary_names_both_coverages(pinned):
    a, _ = pinned
    line = analyse.summary(a).splitlines()[1]
    assert f"coverage {100 * a.doc['cov']:.2f} % of all cells, {100 * a.doc['free_cov']:.2f} % of reachable free " \
           "cells" in line, line
