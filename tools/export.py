"""`swarm export FILE --foxglove OUT.mcap`: what the Foxglove app draws, from a binswarm recording.

A recording (tools/recording.py) holds the bus traffic as schemaless msgpack, which Foxglove can
only list and plot. The export replays it, in log-time order, through the scene the live viewer
draws (swarm.net.scene: its topics, schemas and coordinates) and writes what comes out with the
Foxglove SDK's MCAP writer: the official ``foxglove.Grid``, ``foxglove.SceneUpdate`` and
``foxglove.Log`` schemas (protobuf), which the 3D, Plot and Log panels draw, and ``/stats``.

It reads across a recording's segments (a recorder restarted mid-run). A step the recording
lacks is drawn where the robots were then (:func:`steps_across_gaps`) and named in the Log panel;
a truncated recording exports everything up to the last step whose position can be told.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import foxglove
import numpy as np
from foxglove.messages import LogLevel

from swarm.core.route_plan import PLAN_KEY, RoutePlan
from swarm.net import protocol as P
from swarm.net.scene import (FRAME, TOPIC_BIN, TOPIC_COVERAGE, TOPIC_EVENTS, TOPIC_MAP, TOPIC_ROBOTS, TOPIC_STATS, Out,
                             Scene, SceneChannels)
from swarm.planners.config import PlannerConfig, config_from_dict
from tools.recording import (Logged, Recording, RecordingError, RunIndex, inside_of, read_recording, run_result,
                             step_ranges, track_of, trusted_result)

log = logging.getLogger(__name__)

FINAL_SLACK_NS = 500_000_000  # see _presence: how far a robot's departure may precede the final event


# ------------------------------------------------------------------------------ what the recording says

@dataclass
class _Run:
    """The parts of a recording the export draws: its index, checked, and its steps 0..K (a step
    the recording lacks rebuilt: :func:`steps_across_gaps`)."""

    rec: Recording
    index: RunIndex
    obstacles: np.ndarray
    plans: dict[int, RoutePlan]                    # step made -> the binswarm plan its tokens carried
    steps: list[Logged[P.StepMsg]] = field(init=False)

    def __post_init__(self) -> None:
        self.steps = steps_across_gaps(self.index, self.obstacles.shape)

    @property
    def rebuilt(self) -> list[int]:
        """The steps the recording lacks, drawn where the robots were then."""
        return [k for k, ev in enumerate(self.steps) if ev.seq < 0]

    @property
    def last_step(self) -> int:
        return len(self.steps) - 1

    @property
    def first_time(self) -> int:
        t = self.steps[0].log_time
        return t if self.index.first_time is None else min(self.index.first_time, t)

    @property
    def last_time(self) -> int:
        t = self.steps[-1].log_time
        return t if self.index.last_time is None else max(self.index.last_time, t)

    def window(self, step: int) -> tuple[int, int]:
        """The log times a step's own messages are drawn within: from its step event to just
        before the next one (a message logged out of that order is drawn at the nearer end)."""
        start = self.steps[step].log_time
        end = self.steps[step + 1].log_time - 1 if step < self.last_step else self.last_time
        return start, max(start, end)


def plans_of(extras: dict[int, list[dict]], robots: int, shape: tuple[int, int], src: str) -> dict[int, RoutePlan]:
    """Step -> the binswarm plan its tokens handed on (``extras``: each step's token extras that
    carry one). Every token of a step carries the same plan; a step where none reads as a plan of
    that step is logged and left out."""
    plans = {}
    for step, found in extras.items():
        good = [p for p in (RoutePlan.in_token(e, robots, shape) for e in found) if p is not None and p.step == step]
        if good:
            plans[step] = good[0]
        else:
            log.warning("%s: the binswarm plan in the tokens of step %d is malformed: not drawn", src, step)
    return plans


def plan_extras(index: RunIndex) -> dict[int, list[dict]]:
    """Step -> the extras of its tokens that carry a binswarm plan (steps without one left out)."""
    out = {}
    for k in sorted(index.steps):
        found = [m.extra for m in index.steps[k].tokens.values() if PLAN_KEY in m.extra]
        if found:
            out[k] = found
    return out


def steps_across_gaps(index: RunIndex, shape: tuple[int, int]) -> list[Logged[P.StepMsg]]:
    """The step events of steps 0, 1, ... to the last one recorded (all of the same swarm: _load
    checks it); one the recording lacks (a gap) is rebuilt where the robots were then can be told
    (tools.recording.track_of: the step's observations, the run result), logged halfway between
    its neighbours, and ends the list where nothing can."""
    events = index.events()
    if not events:
        return []
    n = len(events[min(events)].msg.positions)
    done = index.done.msg if index.done is not None else None
    paths, _ = trusted_result(run_result(done), shape, n)
    track = track_of(events, index, n, paths, inside_of(shape))
    out: list[Logged[P.StepMsg]] = []
    for k in range(track.steps + 1):
        ev = events.get(k)
        if ev is None:
            before = out[-1].log_time if out else min(e.log_time for e in events.values())
            after = min((e.log_time for j, e in events.items() if j > k), default=before)
            ev = Logged((before + after) // 2, -1, P.StepMsg(k, track.positions[k], track.alive[k], 0.0, False, []))
        out.append(ev)
    return out


def _load(src: str | Path) -> _Run:
    rec = read_recording(src)
    try:
        grid = rec.grid()
    except ValueError as e:
        raise RecordingError(f"{src}: the recorded map is malformed: {str(e).splitlines()[0]}") from None
    if grid is None:
        raise RecordingError(f"{src}: no map attached (not a binswarm recording?)")
    obstacles = np.asarray(grid.obstacles, bool)
    index = RunIndex.of(rec)
    events = index.events()
    if not events:
        raise RecordingError(f"{src}: no step of the run was recorded (nothing to export)")
    n = len(events[min(events)].msg.positions)
    if any(len(ev.msg.positions) != n for ev in events.values()):
        raise RecordingError(f"{src}: the step messages disagree on the number of robots")
    run = _Run(rec, index, obstacles, plans_of(plan_extras(index), n, obstacles.shape, str(src)))
    if run.rebuilt:
        log.warning("%s: steps %s are missing from the recording: drawn from where the robots were then", src,
                    step_ranges(run.rebuilt))
    if run.last_step < max(events):
        log.warning("%s: nothing tells where the robots were at step %d; exporting steps 0-%d only", src,
                    run.last_step + 1, run.last_step)
    return run


def _planner_config(run: _Run) -> PlannerConfig:
    try:
        return config_from_dict(run.rec.params())
    except (ValueError, TypeError) as e:
        raise RecordingError(f"{run.rec.path}: the recorded algorithm parameters are unusable: {e}") from None


# ------------------------------------------------------------------------------ the recording, through the scene

#: (log time, step, order among equal times, what it draws); step -1 before the steps, LAST after them
Feed = tuple[int, int, int, Callable[[], list[Out]]]
LAST = 1 << 62


def _presence(run: _Run, scene: Scene) -> list[Feed]:
    """Joins and leaves. A robot quits on the final step event; the recorder may hear its
    liveliness token go before that event's sample (two channels, no common order), so a
    departure just before the final event of a finished run is the run ending too."""
    end_time = run.index.done.log_time if run.index.done else None
    final_seen = run.steps[-1].msg.final
    out: list[Feed] = []
    for t, key, alive in run.index.liveliness:
        role = key.rsplit("/", 1)[-1]
        ended = ((end_time is not None and t >= end_time)
                 or (final_seen and t >= run.steps[-1].log_time - FINAL_SLACK_NS))
        out.append((t, LAST, 1, lambda t=t, role=role, alive=alive, ended=ended: scene.on_presence(t, role, alive, ended)))
    return out


def _step_feeds(run: _Run, scene: Scene, k: int) -> list[Feed]:
    """Step k: its event, the targets its observations report, each robot's move and each token,
    at their log times within the step's window."""
    ev = run.steps[k]
    lo, hi = run.window(k)
    st = run.index.steps.get(k)
    found = sorted({tuple(c) for o in (st.observations.values() if st else ()) for c in o.targets})
    out: list[Feed] = [(ev.log_time, k, 2, lambda: scene.on_step(ev.log_time, ev.msg)),
                       (ev.log_time, k, 3, lambda: scene.on_targets(ev.log_time, found))]
    for m in (st.moves.values() if st else ()):
        t = min(max(m.log_time, lo), hi)
        out.append((t, k, 4, lambda t=t, m=m: scene.on_move(t, m.msg)))
    for to, tok in (st.tokens.items() if st else ()):
        t = min(max(st.token_times[to], lo), hi)
        out.append((t, k, 5, lambda t=t, tok=tok: scene.on_token(t, tok)))
    return out


def _notes(run: _Run, scene: Scene) -> list[Feed]:
    """What the export itself has to say: the run's result, steps it drew without their record,
    a recording that ends early."""
    out: list[Feed] = []
    if run.index.done is not None:
        done = run.index.done
        out.append((done.log_time, LAST, 6, lambda: scene.on_done(done.log_time, done.msg)))
    if run.rebuilt:
        t = run.steps[run.rebuilt[0]].log_time
        text = f"steps {step_ranges(run.rebuilt)} are missing from the recording: robots drawn where they were then"
        out.append((t, LAST, 7, lambda: [scene.log(t, LogLevel.Warning, text, "export")]))
    if run.rec.tail_torn:
        text = f"recording truncated: exported steps 0-{run.last_step}"
    elif run.index.done is None:
        text = f"the recording ends without the run's result (last step {run.last_step})"
    else:
        return out
    out.append((run.last_time, LAST, 7, lambda: [scene.log(run.last_time, LogLevel.Warning, text, "export")]))
    return out


def scene_of(run: _Run) -> Iterator[Out]:
    """Everything the scene draws of the run, in log-time order, drawn as it is consumed (the
    messages of a long run with large grids need not all be held at once)."""
    scene = Scene(run.obstacles, _planner_config(run).bin)
    meta = {**run.rec.meta, "run": run.rec.run or "?"}
    feeds: list[Feed] = [(run.first_time, -1, 0, lambda: scene.start(run.first_time, meta,
                                                                  len(run.steps[0].msg.positions)))]
    feeds += _presence(run, scene) + _notes(run, scene)
    for k in range(len(run.steps)):
        feeds += _step_feeds(run, scene, k)
    feeds.sort(key=lambda f: f[:3])
    return (out for *_, draw in feeds for out in draw())


# ------------------------------------------------------------------------------ the export

@dataclass
class ExportSummary:
    src: Path
    out: Path
    run: str
    robots: int
    steps: int                      # step messages exported (steps 0 .. steps-1)
    truncated: bool
    finished: bool                  # the run's done message was recorded
    messages: dict[str, int] = field(default_factory=dict)   # topic -> messages written
    plans: int = 0                  # binswarm plans drawn (as route/<i> entities on /robots)

    @property
    def total(self) -> int:
        return sum(self.messages.values())

    def line(self) -> str:
        vbin = sum(v for k, v in self.messages.items() if k.endswith("/vbin"))
        core = ", ".join(f"{t} {self.messages.get(t, 0)}" for t in
                         (TOPIC_MAP, TOPIC_COVERAGE, TOPIC_BIN, TOPIC_ROBOTS, TOPIC_STATS, TOPIC_EVENTS))
        state = " (recording truncated)" if self.truncated else "" if self.finished else " (run not finished)"
        plans = f", binswarm plans {self.plans}" if self.plans else ""
        return (f"{self.out}: {self.total} Foxglove messages from {self.steps} steps of run {self.run or '?'} "
                f"({self.robots} robots): {core}, /robot*/vbin {vbin}{plans}{state}")


def write_scene(outs: Iterable[Out], out: Path, metadata: dict[str, str]) -> dict[str, int]:
    """Write ``outs`` with the SDK's MCAP writer, atomically (a temporary file renamed);
    topic -> messages written."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    context = foxglove.Context()
    try:
        with foxglove.open_mcap(tmp, allow_overwrite=True, context=context) as writer:
            writer.write_metadata("binswarm.export", metadata)
            channels = SceneChannels(context)
            for o in outs:
                channels.log(o)
            channels.close()
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return channels.counts


def export_foxglove(src: str | Path, out: str | Path) -> ExportSummary:
    """Write the Foxglove view of recording ``src`` to ``out`` (raises RecordingError, OSError)."""
    src, out = Path(src), Path(out)
    if out.exists() and src.exists() and out.resolve() == src.resolve():
        raise RecordingError(f"{out}: refusing to overwrite the recording itself")
    run = _load(src)
    counts = write_scene(scene_of(run), out, {"source": str(src), "run": run.rec.run, "frame": FRAME,
                                              "steps": str(len(run.steps)), "truncated": str(run.rec.tail_torn)})
    return ExportSummary(src, out, run.rec.run, len(run.steps[0].msg.positions), len(run.steps),
                         run.rec.tail_torn, run.index.done is not None, counts,
                         sum(1 for k in run.plans if k <= run.last_step))
