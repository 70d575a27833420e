"""`swarm replay FILE`: the run again, on a fresh bus or in the core.

* Publish mode re-publishes every recorded sample on its key through a router of its own
  (``--listen``, default a free loopback port), with the recorded spacing divided by
  ``--speed``; liveliness tokens come and go as they did. A live subscriber sees the run again.
* ``--verify`` re-runs every robot's decision from the recorded inputs -- the step event, the
  observations, the token it received -- with the core, and checks that the recorded move and
  the token it handed on (VBIN bit for bit, decided cells, planned paths, planner data) match.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarm import protocol as P
from swarm.belief import Belief
from swarm.cooperation import Token, decision_order
from swarm.geometry import heading_of
from swarm.planners import DecisionContext, make_planner, take_turn
from swarm.planners.base import config_from_dict
from swarm.robot import observation_of, token_from_msg, token_to_msg
from tools.recording import KIND_LIVELINESS, Recording, RecordingError, read_recording

log = logging.getLogger(__name__)


@dataclass
class Verification:
    decisions: int = 0
    tokens: int = 0
    mismatches: list[str] = field(default_factory=list)
    unverified_tail: int | None = None  # first step of a truncated recording's incomplete tail

    @property
    def ok(self) -> bool:
        return self.decisions > 0 and not self.mismatches


@dataclass
class StepInputs:
    event: P.StepMsg | None = None
    obs: dict[int, P.ObservationMsg] = field(default_factory=dict)
    tokens: dict[int, P.TokenMsg] = field(default_factory=dict)
    moves: dict[int, P.MoveMsg] = field(default_factory=dict)


def index_by_step(rec: Recording) -> dict[int, StepInputs]:
    steps: dict[int, StepInputs] = defaultdict(StepInputs)
    for _, env in rec.envelopes():
        m = env.msg
        if isinstance(m, P.StepMsg):
            steps[m.step].event = m
        elif isinstance(m, P.ObservationMsg):
            steps[m.step].obs[m.robot] = m
        elif isinstance(m, P.TokenMsg):
            steps[m.step].tokens[m.to] = m
        elif isinstance(m, P.MoveMsg):
            steps[m.step].moves[m.robot] = m
    return dict(steps)


def tokens_equal(a: P.TokenMsg, b: P.TokenMsg) -> str | None:
    """None when equal, else which part differs."""
    for name in ("order", "decided", "planned", "vbin_q", "vbin_searched", "extra"):
        x, y = getattr(a, name), getattr(b, name)
        if name in ("decided", "planned"):
            x, y = [tuple(v) for v in x], [tuple(v) for v in y]
        if x != y:
            return name
    return None


def verify(rec: Recording) -> Verification:
    grid = rec.grid()
    if grid is None or "algorithm" not in rec.meta:
        raise RecordingError(f"{rec.path}: no map or run metadata: not a binswarm recording")
    shape = grid.obstacles.shape
    config = config_from_dict(rec.params())
    planner = make_planner(rec.meta["algorithm"], config)
    seed, n = int(rec.meta["seed"]), int(rec.meta["robots"])
    budget = int(rec.meta["steps"]) if "steps" in rec.meta else None
    beliefs = [Belief.empty(shape, config.bin) for _ in range(n)]
    headings: list[int | None] = [None] * n
    memory: list[dict] = [{} for _ in range(n)]
    prev: list[tuple[int, int] | None] = [None] * n
    lo, hi = -config.bin.D, config.bin.B
    out = Verification()
    steps = index_by_step(rec)
    for k in sorted(steps):
        inputs = steps[k]
        ev = inputs.event
        if ev is None or ev.final:
            continue
        positions = np.array(ev.positions, dtype=np.int64)
        alive = np.array(ev.alive, bool)
        for i in range(n):
            here = (int(positions[i][0]), int(positions[i][1]))
            if prev[i] is not None:
                d = heading_of((here[0] - prev[i][0], here[1] - prev[i][1]))
                headings[i] = d if d is not None else headings[i]
            prev[i] = here
        live = [i for i in range(n) if alive[i]]
        if rec.truncated and set(live) - set(inputs.moves):
            out.unverified_tail = k  # the recording was cut inside this step
            break
        if set(live) - set(inputs.obs):
            out.mismatches.append(f"step {k}: observations missing for robots {sorted(set(live) - set(inputs.obs))}")
            continue
        for i in live:
            for j in live:
                beliefs[i].apply(observation_of(inputs.obs[j]))
            beliefs[i].update_bin()
        order = decision_order(positions, seed, k, alive)
        for idx, r in enumerate(order):
            if idx == 0:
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
            move = inputs.moves.get(r)
            if move is None:
                out.mismatches.append(f"step {k}: no move recorded for robot {r}")
            elif move.cell != decision.next_cell(here) or [tuple(c) for c in move.path] != list(decision.path):
                out.mismatches.append(f"step {k}: robot {r} recorded {move.cell}, the core decides {decision.next_cell(here)}")
            if idx + 1 < len(order):
                succ = order[idx + 1]
                recorded = inputs.tokens.get(succ)
                if recorded is not None:
                    out.tokens += 1
                    diff = tokens_equal(token_to_msg(token, succ, shape), recorded)
                    if diff:
                        out.mismatches.append(f"step {k}: the token robot {r} handed to robot {succ} differs in {diff}")
    return out


def publish(rec: Recording, speed: float, listen: str | None, wait_s: float) -> int:
    """Re-publish the recording on a router of our own; returns the number of samples sent."""
    from swarm.transport import free_port, open_session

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
                import msgpack

                alive = bool(msgpack.unpackb(r.data).get("alive"))
                if alive and r.topic not in tokens:
                    tokens[r.topic] = session.liveliness().declare_token(r.topic)
                elif not alive and r.topic in tokens:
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
