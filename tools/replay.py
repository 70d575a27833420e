"""`swarm replay FILE`: the run again, on a fresh bus or in the core.

* Publish mode re-publishes every recorded sample on its key through a router of its own
  (``--listen``, default a free loopback port), with the recorded spacing divided by
  ``--speed``; liveliness tokens come and go as they did. A live subscriber sees the run again.
* ``--verify`` re-runs every robot's decision from the recorded inputs -- the step event, the
  observations (the world's one message per step, or in older recordings each robot's own and
  the copies the world served), the token it received -- with the core, and checks that the recorded move and the token it handed on
  (VBIN bit for bit, decided cells, planned paths, planner data) match. A robot that made no
  move (it died or froze) is skipped, as the swarm went around it; the robot after it planned on
  a token rebuilt as it did (:func:`swarm.net.robot.token_around`) from the token handed to the
  first robot it went around (recorded as handed on, or as that robot or its predecessor served
  it on request) and the moves it kept clear of (recorded as sent, or as the world served them). A robot that made no move the
  step before resynchronised: it plans on the state the world served (recorded, as every served
  reply is) and, if its process was restarted (its messages' sequence numbers start again), with
  an empty planner memory. The inputs come from :class:`tools.recording.RunIndex` (the first
  recorded copy of each message).
* A run with local decision chains (``--chains local``, swarm.core.chains) is verified on its
  schedule: each robot, in schedule order, plans on its own BIN with the parts its parents sent
  it (``robot/J/part/K``), as :func:`swarm.net.robot.token_of_parts` built it, but the parents
  its move says it went around, whose moves it kept clear of (recorded as sent, or as the world
  served them); the move, and every part it sent to a child (VBIN patch bit for bit), must match
  what the core gives. A part missing for a parent it did not go around, a parent gone around
  that is not one, or a part sent to a robot that is not a child, is a mismatch.
* A gap (a step not recorded, a hole in a sender's sequence: a message the recording lacks) is
  not a mismatch: its steps are listed, and verification goes on from the next step whose
  shared state the world published (swarm.net.world's keyframes), on that state; a planner that
  keeps a memory from step to step (``Planner.keeps_memory``) stops there instead.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarm.core.belief import Belief
from swarm.core.chains import Schedule, part_of, schedule
from swarm.core.cooperation import Token
from swarm.core.geometry import heading_of
from swarm.net import protocol as P
from swarm.net.recording_format import KIND_LIVELINESS, liveliness_alive
from swarm.net.robot import (observation_windows, part_to_msg, resynced, token_around, token_from_msg, token_of_parts,
                             token_to_msg)
from swarm.net.transport import free_port, open_session
from swarm.planners import DecisionContext, make_planner, take_turn
from swarm.planners.config import config_from_dict
from tools.recording import Recording, RecordingError, RunIndex, StepIndex, read_recording

log = logging.getLogger(__name__)


@dataclass
class Verification:
    decisions: int = 0
    tokens: int = 0
    parts: int = 0  # local chains: the parts re-run and compared (tokens: the single chain's)
    mismatches: list[str] = field(default_factory=list)
    skipped: list[tuple[int, int]] = field(default_factory=list)  # (step, robot): no move recorded, gone around
    unverified_tail: int | None = None  # first step of a truncated recording's incomplete tail
    missing: list[int] = field(default_factory=list)  # steps the recording does not hold whole (gaps)
    unverified: list[int] = field(default_factory=list)  # steps after a gap, before the state was recorded again
    stopped: str | None = None  # why the decisions after a gap cannot be re-run at all

    @property
    def ok(self) -> bool:
        return self.decisions > 0 and not self.mismatches


def tokens_equal(a: P.TokenMsg, b: P.TokenMsg) -> str | None:
    """None when equal, else which part differs."""
    for name in ("order", "decided", "planned", "vbin_q", "vbin_searched", "extra"):
        x, y = getattr(a, name), getattr(b, name)
        if name in ("decided", "planned"):
            x, y = [tuple(v) for v in x], [tuple(v) for v in y]
        if x != y:
            return name
    return None


def parts_equal(a: P.PartMsg, b: P.PartMsg) -> str | None:
    """None when equal (every field; the VBIN patch byte for byte), else which field differs."""
    for name in a.__struct_fields__:
        x, y = getattr(a, name), getattr(b, name)
        if name == "path":
            x, y = [tuple(v) for v in x], [tuple(v) for v in y]
        elif name in ("cell", "rows", "cols"):
            x, y = tuple(x), tuple(y)
        if x != y:
            return name
    return None


def token_of_recorded_parts(k: int, sched: Schedule, move: P.MoveMsg, inputs: StepIndex, belief: Belief,
                            vbin: bool, lo: float, hi: float) -> Token | str:
    """Local chains: the token robot ``move.robot`` planned on (as RobotProcess.parts_for built
    it: its BIN, its parents' recorded parts but those of ``move.around``, the kept moves of
    those), or what is wrong with the record."""
    me, parents = move.robot, sched.parents[move.robot]
    around = list(move.around)
    if around != [p for p in parents if p in set(around)]:
        stray = [p for p in around if p not in parents]
        if stray:
            return f"robot {me} went around {stray}, not its parents {parents}"
        return f"robot {me} went around {around}, not its parents {parents} in schedule order"
    missing = [p for p in parents if p not in around and (me, p) not in inputs.parts]
    if missing:
        return f"no part recorded from robot(s) {missing} for robot {me}, which it planned on"
    moves = {**inputs.served_moves, **{i: m.msg for i, m in inputs.moves.items()}}
    if not set(move.kept) <= set(moves):
        return f"robot {me} kept clear of the moves of {move.kept}, not all recorded"
    parts = {p: inputs.parts[(me, p)] for p in parents if p not in around}
    return token_of_parts(k, sched, me, belief, vbin, parts, around, {i: moves[i] for i in move.kept}, lo, hi)


def check_parts(k: int, sched: Schedule, robot: int, token: Token, here: tuple[int, int], radius: int | None,
                inputs: StepIndex, out: Verification) -> None:
    """Local chains: each recorded part ``robot`` sent against the one the core's decision
    (``token`` right after it) gives; a part to a robot that is not its child is a mismatch."""
    children = sched.children[robot]
    part = part_of(token, robot, here, radius)
    for c in children:
        recorded = inputs.parts.get((c, robot))
        if recorded is not None:
            out.parts += 1
            diff = parts_equal(part_to_msg(part, k, c), recorded)
            if diff:
                out.mismatches.append(f"step {k}: the part robot {robot} sent to robot {c} differs in {diff}")
    stray = sorted(to for to, sender in inputs.parts if sender == robot and to not in children)
    if stray:
        out.mismatches.append(f"step {k}: robot {robot} sent parts to {stray}, not its children {children}")


def token_gone_around(k: int, order: list[int], idx: int, move: P.MoveMsg, inputs: StepIndex,
                      shape: tuple[int, int], lo: float, hi: float) -> Token | str:
    """The token robot ``order[idx]`` planned on when the chain went around ``move.around`` (as
    RobotProcess.take_over built it: the input of the first of them, the kept moves), or what is
    wrong with the record. The token it was late to receive, if any, is recorded too: not that one."""
    first, me = move.around[0], order[idx]
    if first not in order[:idx] or move.around != order[order.index(first):idx]:
        return f"robot {me} went around {move.around}, not the robots just before it"
    held = None
    if first != order[0]:
        held = inputs.tokens.get(first)
        if held is None:
            return f"no token recorded for robot {first}, whose input robot {me} planned on"
    moves = {**inputs.served_moves, **{i: m.msg for i, m in inputs.moves.items()}}
    if not set(move.kept) <= set(moves):
        return f"robot {me} kept clear of the moves of {move.kept}, not all recorded"
    return token_around(k, order, held, move.around, {i: moves[i] for i in move.kept}, shape, lo, hi)


def verify(rec: Recording) -> Verification:
    grid = rec.grid()
    if grid is None or "algorithm" not in rec.meta:
        raise RecordingError(f"{rec.path}: no map or run metadata: not a binswarm recording")
    shape = grid.obstacles.shape
    config = config_from_dict(rec.params())
    planner = make_planner(rec.meta["algorithm"], config)
    separation = planner.separation()  # None: the single chain
    radius = None if separation is None else planner.token_reach().patch  # local chains: the parts' VBIN patch
    seed, n = int(rec.meta["seed"]), int(rec.meta["robots"])
    budget = int(rec.meta["steps"]) if "steps" in rec.meta else None
    beliefs = [Belief.empty(shape, config.bin) for _ in range(n)]
    headings: list[int | None] = [None] * n
    memory: list[dict] = [{} for _ in range(n)]
    prev: list[tuple[int, int] | None] = [None] * n
    lo, hi = -config.bin.D, config.bin.B
    out = Verification()
    index = RunIndex.of(rec)
    steps = index.steps
    holes = index.incomplete_steps()
    last_decided: dict[int, int] = {}  # robot -> the last step it made a move
    announced = [k for k, st in steps.items() if st.event is not None]
    # a run stopped mid-way (Ctrl-C: the file is whole, the run is not), or a torn last segment,
    # ends in a step it may not have recorded whole
    finished = any(steps[k].event.msg.final for k in announced)
    end = max(announced, default=-1)
    stale = False  # a gap since the last step verified: the beliefs are out of date
    for k in range(end + 1):
        inputs = steps.get(k)
        if inputs is None or inputs.event is None:
            out.missing.append(k)
            stale = True
            continue
        if inputs.event.msg.final:
            continue
        ev = inputs.event.msg
        positions = np.array(ev.positions, dtype=np.int64)
        alive = np.array(ev.alive, bool)
        for i in range(n):
            here = (int(positions[i][0]), int(positions[i][1]))
            if prev[i] is not None and not stale:  # across a gap: the heading comes with the state
                d = heading_of((here[0] - prev[i][0], here[1] - prev[i][1]))
                headings[i] = d if d is not None else headings[i]
            prev[i] = here
        live = [i for i in range(n) if alive[i]]
        if k == end and (rec.tail_torn or not finished) and set(live) - set(inputs.moves):
            out.unverified_tail = k  # the recording was cut inside this step
            break
        if k in holes or set(live) - set(inputs.observations):
            out.missing.append(k)  # a message of this step is not in the recording
            stale = True
            continue
        if stale:  # after a gap: on from the first step whose state the world published
            if planner.keeps_memory:
                out.stopped = (f"{planner.name} keeps a memory from step to step that the recording does not hold: "
                               f"its decisions after the gap cannot be re-run")
                break
            if inputs.state is None:  # (the index files a state under its own step)
                out.unverified.append(k)
                continue
            for i in range(n):
                beliefs[i], headings[i] = resynced(inputs.state, i, shape, config.bin)
                last_decided[i] = k - 1
            stale = False
        else:
            windows = observation_windows(inputs.observations[j] for j in live)
            for i in live:
                beliefs[i].apply_windows(*windows)
                beliefs[i].update_bin()
        sched = schedule(positions, seed, k, alive, separation)  # separation None: Algorithm 4's chain
        order = sched.order
        for idx, r in enumerate(order):
            if r not in inputs.moves:  # it never decided (it died or froze): the chain went around it
                out.skipped.append((k, r))
                continue
            move = inputs.moves[r].msg
            if k > 0 and last_decided.get(r) != k - 1:
                # it made no move the step before (frozen, counted out, restarted): it resynchronised
                if inputs.state is None:
                    out.mismatches.append(f"step {k}: robot {r} resynchronised, but no state was recorded")
                    continue
                beliefs[r], headings[r] = resynced(inputs.state, r, shape, config.bin)
                before = steps[last_decided[r]].moves.get(r) if last_decided.get(r) in steps else None
                if before is not None and inputs.moves[r].seq <= before.seq:
                    memory[r] = {}  # its messages count from 0 again: a new process, what the planner kept is gone
            last_decided[r] = k
            if separation is not None:
                token = token_of_recorded_parts(k, sched, move, inputs, beliefs[r], radius is not None, lo, hi)
                if isinstance(token, str):
                    out.mismatches.append(f"step {k}: {token}")
                    continue
            elif move.around:
                token = token_gone_around(k, order, idx, move, inputs, shape, lo, hi)
                if isinstance(token, str):
                    out.mismatches.append(f"step {k}: {token}")
                    continue
            elif idx == 0:
                token = Token(k, order)
            elif r in inputs.tokens:
                token = token_from_msg(inputs.tokens[r], shape, lo, hi)
                if token.order != order:
                    out.mismatches.append(f"step {k}: robot {r} received order {token.order}, expected {order}")
                    continue
            else:
                out.mismatches.append(f"step {k}: no token recorded for robot {r}")
                continue
            here = (int(positions[r][0]), int(positions[r][1]))
            ctx = DecisionContext(r, k, seed, positions, beliefs[r], headings[r], memory[r], budget)
            decision = take_turn(planner, ctx, token)
            out.decisions += 1
            decided = decision.next_cell(here)
            if move.cell != decided or [tuple(c) for c in move.path] != list(decision.path):
                out.mismatches.append(f"step {k}: robot {r} recorded {move.cell}, the core decides {decided}")
            if separation is not None:
                check_parts(k, sched, r, token, here, radius, inputs, out)
            elif idx + 1 < len(order):
                succ = order[idx + 1]
                recorded = inputs.tokens.get(succ)
                if recorded is not None:
                    out.tokens += 1
                    diff = tokens_equal(token_to_msg(token, succ), recorded)
                    if diff:
                        out.mismatches.append(f"step {k}: the token robot {r} handed to robot {succ} differs in {diff}")
    return out


def publish(rec: Recording, speed: float, listen: str | None, wait_s: float) -> int:
    """Re-publish the recording on a router of our own; returns the number of samples sent."""
    endpoint = listen or f"tcp/127.0.0.1:{free_port()}"
    session = open_session("router", listen=[endpoint])
    log.warning("replaying run %s on %s (subscribe to %s)", rec.run, endpoint, P.key_all(rec.run))
    tokens: dict[str, object] = {}
    sent = 0
    try:
        time.sleep(wait_s)  # let subscribers connect
        t0_rec = rec.records[0].log_time if rec.records else 0
        t0 = time.monotonic()
        for r in rec.records:
            if speed > 0:
                due = t0 + (r.log_time - t0_rec) / 1e9 / speed
                delay = due - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            if r.kind == KIND_LIVELINESS:
                alive = liveliness_alive(r.data)  # None: an unreadable change, left out
                if alive is True and r.topic not in tokens:
                    tokens[r.topic] = session.liveliness().declare_token(r.topic)
                elif alive is False and r.topic in tokens:
                    tokens.pop(r.topic).undeclare()
            else:
                session.put(r.topic, r.data)
                sent += 1
        time.sleep(0.2)
    finally:
        for t in tokens.values():
            t.undeclare()
        session.close()
    return sent


def load(path: str | Path) -> Recording:
    return read_recording(path)
