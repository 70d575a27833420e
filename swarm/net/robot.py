"""`swarm robot`: one robot as its own OS process, over Zenoh.

Each step: wait for the world's step event and its observations of every robot (one message)
-> merge them -> BIN update -> the decision chain (wait for the predecessor's token, or start
it) -> send the token to the successor, then the move to the world. A robot receives only its
own token; where the chain is, when a token is late, it asks the robots before it (each serves
what it holds) and the world (the moves so far). Under local chains (swarm.core.chains) it waits
for a part from each of its parents instead, and sends its own to each robot that waits for it.
The maths is the core's (swarm.core.belief, swarm.core.cooperation, swarm.planners): this module only adds
transport and waiting, so the paths equal `swarm sim`'s.
"""

from __future__ import annotations

import itertools
import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import zenoh

from swarm.net import protocol as P
from swarm.core.belief import Belief
from swarm.core.bin import BinParams
from swarm.core.chains import Part, Schedule, part_of, schedule, token_from_parts
from swarm.core.cooperation import Token, record_decision
from swarm.core.geometry import heading_of
from swarm.planners import DecisionContext, make_planner, take_turn
from swarm.planners.config import config_from_dict
from swarm.core.rng import Purpose, rng_for
from swarm.net.credentials import Credentials
from swarm.net.transport import RECORDER_SETTLE_S, RECORDER_WAIT_S, Bus, ConnectError, Inbound, join

log = logging.getLogger(__name__)

# How long a robot waits for a holder in the decision chain, in units of its wait (a quarter of
# the step deadline); see RobotProcess.token_for.
MOVED_GRACE = 0.4  # after the holder's move is seen at the world, for its token to come
GRACE_PER_ROBOT = 0.01  # s: the same on a loaded machine, per robot of the swarm (RobotProcess.grace)
HOLD_BOUND = 40.0  # a holder that answers but holds its input this long (10 deadlines) is skipped
ASK_MAX = 4.0  # the longest pause between asks about a slow holder
ASK_PER_HOP_S = 0.02  # s: a robot n-th in the order first asks after n of these, if that is longer than its wait
#: The longest a waiting robot sleeps. Whatever it waits for wakes it at once (every message,
#: liveliness change and served reply goes through its inbox) and its timed checks say when they
#: are due, so this is only a backstop: robots that looked every 50 ms woke twenty times a second
#: for nothing, with a hundred of them waiting their turn on two cores.
IDLE_WAKE_S = 1.0
#: What wakes the main thread when a zenoh thread queued something for it to publish.
WAKE = Inbound("", None)


class RobotError(RuntimeError):
    """The run cannot go on for this robot (no world, timeout); one line for the user."""


class LaunchEnded(Exception):
    """The launch announced its end (:class:`swarm.net.protocol.EndMsg`): stop now, whatever the
    robot was waiting for."""


def token_to_msg(token: Token, to: int) -> P.TokenMsg:
    return P.TokenMsg(token.step, to, list(token.order), [(r, c[0], c[1]) for r, c in token.decided.items()],
                      list(token.planned),
                      None if token.vbin_Q is None else P.pack_float_grid(token.vbin_Q),
                      None if token.vbin_searched is None else P.pack_bool_grid(token.vbin_searched),
                      token.extra)


def token_from_msg(msg: P.TokenMsg, shape: tuple[int, int], lo: float, hi: float) -> Token:
    return Token(msg.step, list(msg.order), {r: (a, b) for r, a, b in msg.decided}, list(msg.planned),
                 None if msg.vbin_q is None else P.unpack_float_grid(msg.vbin_q, shape, lo, hi),
                 None if msg.vbin_searched is None else P.unpack_bool_grid(msg.vbin_searched, shape),
                 dict(msg.extra))


def part_to_msg(part: Part, step: int, to: int) -> P.PartMsg:
    if part.q is None or part.swept is None:
        return P.PartMsg(part.robot, step, to, part.cell, list(part.path))
    return P.PartMsg(part.robot, step, to, part.cell, list(part.path), part.rows, part.cols,
                     P.pack_float_grid(part.q), P.pack_bool_grid(part.swept))


def part_from_msg(msg: P.PartMsg, lo: float, hi: float) -> Part:
    if msg.q is None or msg.swept is None:
        return Part(msg.robot, tuple(msg.cell), tuple(msg.path))
    shape = msg.patch_shape()
    return Part(msg.robot, tuple(msg.cell), tuple(msg.path), tuple(msg.rows), tuple(msg.cols),
                P.unpack_float_grid(msg.q, shape, lo, hi), P.unpack_bool_grid(msg.swept, shape))


def token_of_parts(step: int, sched: Schedule, robot: int, belief: Belief, vbin: bool, parts: dict[int, P.PartMsg],
                   around: list[int], moves: dict[int, P.MoveMsg], lo: float, hi: float) -> Token:
    """Local chains: the token ``robot`` plans on, from its own BIN and its parents' ``parts``
    (schedule order) but those it went ``around``, whose ``moves`` (if any) it keeps clear of.
    `swarm replay --verify` rebuilds it the same way."""
    got = [part_from_msg(parts[p], lo, hi) for p in sched.parents[robot] if p not in around]
    token = token_from_parts(step, sched.order, belief, got, vbin)
    for p in around:
        move = moves.get(p)
        if move is not None:
            record_decision(token, p, move.cell, tuple(move.path))
    return token


def token_around(step: int, order: list[int], held: P.TokenMsg | None, skipped: list[int],
                 moves: dict[int, P.MoveMsg], shape: tuple[int, int], lo: float, hi: float) -> Token:
    """The token a robot plans on when the chain goes around the ``skipped`` robots: the input
    of the first of them (``held``; None: it was first in the order) plus the moves any of them
    did make, so that nobody collides with those. `swarm replay --verify` rebuilds it the same way."""
    token = Token(step, order) if held is None else token_from_msg(held, shape, lo, hi)
    for robot in skipped:
        move = moves.get(robot)
        if move is not None:
            record_decision(token, robot, move.cell, tuple(move.path))
    return token


def resynced(st: P.StateMsg, robot: int, shape: tuple[int, int], params: BinParams) -> tuple[Belief, int | None]:
    """(the belief, the heading) a robot resumes with from the world's state (`swarm replay
    --verify` rebuilds a resynchronised robot the same way)."""
    belief = Belief(P.unpack_bool_grid(st.searched, shape), P.unpack_bool_grid(st.obstacle, shape),
                    P.unpack_float_grid(st.q, shape, -params.D, params.B), params)
    h = st.headings[robot]
    return belief, (None if h < 0 else h)


def observation_windows(msgs: Iterable[P.ObservationMsg]) -> tuple[np.ndarray, np.ndarray]:
    """A step's observations as :meth:`Belief.apply_windows` takes them: their cells, and their
    windows' obstacle flags one after another (`swarm replay --verify` builds them the same way,
    once a step for all the robots it re-runs)."""
    msgs = list(msgs)
    cells = np.array([m.cell for m in msgs], np.int64).reshape(-1, 2)
    return cells, np.fromiter(itertools.chain.from_iterable(m.obstacles for m in msgs), bool)


@dataclass
class Mailbox:
    """Messages that arrived early wait here until their step comes."""

    steps: dict[int, P.StepMsg] = field(default_factory=dict)
    sensed: dict[int, P.SensedMsg] = field(default_factory=dict)  # step -> every robot's observation
    tokens: dict[tuple[int, int], P.TokenMsg] = field(default_factory=dict)  # (step, to) -> token
    parts: dict[tuple[int, int], P.PartMsg] = field(default_factory=dict)  # (step, sender) -> part for us
    present: set[str] = field(default_factory=set)  # roles whose liveliness token is up
    left: set[str] = field(default_factory=set)  # roles whose token was up and has gone
    done: P.DoneMsg | None = None
    ended: P.EndMsg | None = None  # the launch announced its end

    def gone(self, robot: int) -> bool:
        """Whether ``robot``'s liveliness token went away. A peer whose token has not reached
        this robot yet (the step event can overtake it when the run starts) is not gone: it is
        waited for, and asked, like any other."""
        return P.role_of_robot(robot) in self.left

    def put(self, inbound: Inbound) -> None:
        if inbound.alive is not None:
            role = inbound.key.rsplit("/", 1)[-1]
            if inbound.alive:
                self.present.add(role)
                self.left.discard(role)
            elif role in self.present:
                self.present.discard(role)
                self.left.add(role)
            return
        msg = inbound.env.msg if inbound.env else None
        if isinstance(msg, P.StepMsg):
            self.steps[msg.step] = msg
        elif isinstance(msg, P.SensedMsg):
            self.sensed[msg.step] = msg
        elif isinstance(msg, P.TokenMsg):
            self.tokens[(msg.step, msg.to)] = msg
        elif isinstance(msg, P.PartMsg):
            self.parts.setdefault((msg.step, msg.robot), msg)
        elif isinstance(msg, P.DoneMsg):
            self.done = msg
        elif isinstance(msg, P.EndMsg):
            self.ended = msg

    def latest_step(self, at_least: int) -> P.StepMsg | None:
        """The newest step event not older than ``at_least`` (a robot that fell behind skips ahead)."""
        ready = [k for k in self.steps if k >= at_least]
        return self.steps[max(ready)] if ready else None

    def forget_before(self, step: int) -> None:
        for k in [k for k in self.steps if k < step]:
            del self.steps[k]
        for k in [k for k in self.sensed if k < step]:
            del self.sensed[k]
        for k in [k for k in self.tokens if k[0] < step]:
            del self.tokens[k]
        for k in [k for k in self.parts if k[0] < step]:
            del self.parts[k]


class Chain:
    """What this robot holds in each step's decision chain, for the robots after it that ask
    (:meth:`RobotProcess.on_held`, on zenoh's threads): the token it received and when, the
    token it handed on and when, or, first in the order, when it started the chain."""

    def __init__(self, robot: int) -> None:
        self.robot = robot
        self.inputs: dict[int, tuple[P.TokenMsg, float]] = {}
        self.outputs: dict[int, tuple[P.TokenMsg, float]] = {}
        self.first: dict[int, float] = {}
        self.served: set[tuple[int, int]] = set()  # (step, stage) of replies with a token already published
        self.to_publish: list[P.HeldMsg] = []
        self._lock = threading.Lock()

    def received(self, msg: P.TokenMsg) -> None:
        with self._lock:
            self.inputs.setdefault(msg.step, (msg, time.monotonic()))

    def started(self, step: int) -> None:
        with self._lock:
            self.first.setdefault(step, time.monotonic())

    def handed_on(self, msg: P.TokenMsg) -> None:
        with self._lock:
            self.outputs.setdefault(msg.step, (msg, time.monotonic()))

    def held(self, step: int) -> P.HeldMsg:
        """Where the chain of ``step`` is here; a reply with a token is queued for publishing, once."""
        now = time.monotonic()
        with self._lock:
            if step in self.outputs:
                tok, t = self.outputs[step]
                out = P.HeldMsg(self.robot, step, 2, (now - t) * 1e3, tok)
            elif step in self.inputs:
                tok, t = self.inputs[step]
                out = P.HeldMsg(self.robot, step, 1, (now - t) * 1e3, tok)
            elif step in self.first:
                out = P.HeldMsg(self.robot, step, 1, (now - self.first[step]) * 1e3)
            else:
                out = P.HeldMsg(self.robot, step, 0)
            if out.token is not None and (step, out.stage) not in self.served:
                self.served.add((step, out.stage))
                self.to_publish.append(out)
        return out

    def publishing(self) -> bool:
        """Whether a served reply waits to be published."""
        with self._lock:
            return bool(self.to_publish)

    def take_published(self) -> list[P.HeldMsg]:
        with self._lock:
            out, self.to_publish = self.to_publish, []
        return out

    def forget_before(self, step: int) -> None:
        with self._lock:
            for d in (self.inputs, self.outputs, self.first):
                for k in [k for k in d if k < step]:
                    del d[k]
            self.served = {w for w in self.served if w[0] >= step}


@dataclass(frozen=True)
class Faults:
    """Decision-chain faults injected by the supervisor (``drop:vbin:P``, ``delay:vbin:MS``)."""

    drop_token: float = 0.0
    delay_token_ms: float = 0.0


class RobotProcess:
    """One robot. Tolerates peers that die, freeze or restart, and a world that restarts.

    Waiting is bounded everywhere: a robot whose token does not come within a quarter of the
    step deadline, or whose predecessor goes away, asks the robots before it where the chain is;
    a holder that is gone, or made its move without its token following, is skipped (one that
    is only slow is waited for, up to ten deadlines) -- the robot takes over from the last
    token handed down the order, keeping clear of the moves the skipped robots made (from the
    world). A robot that finds itself behind (frozen, restarted) fetches
    the shared map and BIN from the world and rejoins.
    """

    def __init__(self, bus: Bus, robot: int, timeout: float = 30.0, faults: Faults = Faults()) -> None:
        self.bus, self.robot, self.timeout, self.faults = bus, robot, timeout, faults
        self.mail = Mailbox()
        self.chain = Chain(robot)
        self.config: P.RunConfig | None = None
        self.last_move: P.MoveMsg | None = None
        self.later: list[tuple[float, Callable[[], None]]] = []  # (when, send): what a delay fault holds back
        self.steps_seen = 0  # step events taken so far

    # -- waiting ---------------------------------------------------------------------------
    def pump(self, ready, what: str, timeout: float | None = None, fail: bool = True):
        """Drain the inbox until ``ready()`` returns something; after the timeout RobotError
        (or None when ``fail`` is False)."""
        deadline = time.monotonic() + (self.timeout if timeout is None else timeout)
        while True:
            got = ready()
            if got is not None:
                return got
            left = deadline - time.monotonic()
            if left <= 0:
                if fail:
                    raise RobotError(f"robot {self.robot}: timed out waiting for {what}")
                return None
            self.take_one(min(left, IDLE_WAKE_S))

    def take_one(self, timeout: float) -> None:
        """Publish the replies served since the last call and what a fault delayed until now, then
        file one inbox item (if one comes)."""
        for held in self.chain.take_published():
            self.bus.publish(P.key_held_served(self.bus.run, self.robot), held)
        if self.later:
            now = time.monotonic()
            due = [send for t, send in self.later if t <= now]
            self.later = [(t, send) for t, send in self.later if t > now]
            for send in due:
                send()
            if self.later:
                timeout = min(timeout, max(min(t for t, _ in self.later) - now, 0.001))
        try:
            self.mail.put(self.bus.inbox.get(timeout=timeout))
        except queue.Empty:
            pass
        if self.mail.ended is not None:
            raise LaunchEnded(self.mail.ended.reason)

    def on_token(self, inbound: Inbound) -> None:
        """A token addressed to this robot (zenoh thread): noted for the robots that ask, then filed."""
        self.chain.received(inbound.env.msg)
        self.bus.inbox.put(inbound)

    def on_held(self, query: zenoh.Query) -> None:
        """Any robot may ask where a step's chain is here; a reply that carries a token is also
        published once (:func:`swarm.net.protocol.key_held_served`), so the recording has it."""
        env = self.bus.request(query)
        if env is not None and P.robot_of_role(env.sender) is not None:
            self.bus.reply(query, self.chain.held(env.msg.step))
            if self.chain.publishing():
                self.bus.inbox.put(WAKE)  # the main thread publishes it (take_one)

    def query_world(self, key: str, msg, expect: type, what: str):
        """A world query with bounded retries and backoff (the world may be restarting)."""
        deadline = time.monotonic() + self.timeout
        pause = 0.05
        while True:
            env = self.bus.query(key, msg, expect, timeout=1.0)
            if env is not None:
                return env.msg
            if time.monotonic() + pause > deadline:
                raise RobotError(f"robot {self.robot}: the world did not answer ({what})")
            self.pump(lambda: None, "", timeout=pause, fail=False)
            pause = min(pause * 2, 1.0)

    def fetch_config(self) -> P.RunConfig:
        return self.query_world(P.key_config(self.bus.run), None, P.RunConfig, "no world for this run")

    # -- one step's pieces -----------------------------------------------------------------
    def token_for(self, step: int, order: list[int], shape, lo: float, hi: float,
                  wait_s: float) -> tuple[Token, list[int], list[int]]:
        """(the token this robot plans on, the robots the chain went around for it, those of them
        whose moves it kept clear of): normally its predecessor's token, around nobody.

        Only its own token comes to a robot. When it has waited ``wait_s`` for it (or, n-th in
        the order, n ``ASK_PER_HOP_S``: in a long chain on a loaded machine every robot asking
        after ``wait_s`` is a storm of queries that slows the chain it waits for), or a robot
        before it goes away, it asks where the chain is (:meth:`locate`): the *holder* is the
        latest robot before it that has received its input. A holder is skipped when it is
        *stuck*: gone (its liveliness went: killed, or frozen past its lease), or it made its move
        (the world has it) but its token has not come a :meth:`grace` later (a fault lost
        or delays it), or it has held its input for ``HOLD_BOUND`` wait_s (10 deadlines), or the
        world moved on to the next step meanwhile. A holder that is only slow (a loaded machine:
        alive, still deciding) is waited for and asked again, with a backoff. It is skipped by the
        first robot after it that is still present, so the chain never forks (by whoever waits,
        a ``wait_s`` after it is stuck, in case the robots in between are frozen too). The skipped
        robots' moves, if they made any, are recorded in the token so that nobody collides with
        them. In a fault-free run on an idle machine nobody asks.
        """
        me = order.index(self.robot)
        if me == 0:
            self.chain.started(step)
            return Token(step, order), [], []
        t0 = time.monotonic()
        ask_at = t0 + max(wait_s, me * ASK_PER_HOP_S)  # the chain has ``me`` hops to make first
        every = wait_s  # the pause between asks about a slow holder: doubles up to ASK_MAX wait_s
        gone = self.mail.gone
        seen_gone: set[int] = set()
        moved_at: dict[int, float] = {}  # holder -> when its move was first seen at the world
        stuck_at: dict[int, float] = {}  # holder -> when it was first seen stuck
        while True:
            msg = self.mail.tokens.get((step, self.robot))
            if msg is not None:
                return token_from_msg(msg, shape, lo, hi), [], []
            now_gone = {r for r in order[:me] if gone(r)}
            if time.monotonic() >= ask_at or now_gone - seen_gone:
                seen_gone = now_gone
                where = self.locate(step, order, me, t0, wait_s)
                if isinstance(where, P.TokenMsg):  # handed to this robot and on its way: take it
                    return token_from_msg(where, shape, lo, hi), [], []
                j, held, since = where
                now = time.monotonic()
                base = max(since, t0)
                h = order[j]
                moved_on = self.mail.latest_step(step + 1) is not None  # the world is past this step
                if not gone(h) and not moved_on and h not in moved_at and now - base > wait_s \
                        and h in self.moves_made(step):
                    moved_at[h] = now
                stuck = (gone(h) or moved_on or now - base > HOLD_BOUND * wait_s
                         or (h in moved_at and now - moved_at[h] >= self.grace(wait_s)))
                if stuck:
                    stuck_at.setdefault(h, now)
                    if all(gone(r) for r in order[j + 1:me]) or moved_on or now - stuck_at[h] > wait_s:
                        return self.take_over(step, order, j, me, held, shape, lo, hi)
                    ask_at = stuck_at[h] + wait_s  # the robots in between go first, if they are there
                elif h in moved_at:
                    ask_at = moved_at[h] + self.grace(wait_s)
                elif now - base < wait_s:
                    ask_at = base + wait_s  # ask again when it will have held its input that long
                else:  # alive, still deciding: ask again later (a loaded machine is slow, not faulty)
                    ask_at = min(now + every, base + HOLD_BOUND * wait_s)
                    every = min(every * 2, ASK_MAX * wait_s)
                ask_at = max(ask_at, time.monotonic() + 0.01)
            self.take_one(min(max(ask_at - time.monotonic(), 0.001), IDLE_WAKE_S))  # any inbox item wakes it up

    def grace(self, wait_s: float) -> float:
        """How long a token or part may trail its sender's move at the world before it counts as
        lost: ``MOVED_GRACE`` wait_s, or ``GRACE_PER_ROBOT`` s for each robot of the swarm if that is
        longer (with a hundred processes on two cores, the one that reads a message sent before a
        move can wait that long for a core), twice that in the first two steps, when a swarm
        starting up is at its slowest. By the swarm's size, not its pace: steps slowed by lost
        tokens would lengthen a pace-based grace, and that the steps again."""
        robots = self.config.robots if self.config is not None else 0
        per_robot = GRACE_PER_ROBOT * (2 if self.steps_seen < 3 else 1) * robots
        return max(MOVED_GRACE * wait_s, per_robot)

    def parts_for(self, step: int, sched: Schedule, belief: Belief, vbin: bool, lo: float, hi: float,
                  wait_s: float) -> tuple[Token, list[int], list[int]]:
        """Local chains: (the token this robot plans on, the parents it went around, those of them
        whose moves it kept clear of). It waits for a part from each parent; a parent is gone
        around when its liveliness went, or when it made its move (the world has it) and its part
        has not come a :meth:`grace` later, or after ``HOLD_BOUND`` wait_s, or when the world
        moved on to the next step. A parent that is alive and has not moved is waiting for its
        own parents or deciding: it is waited for (the world's deadline bounds it)."""
        parents = sched.parents[self.robot]
        t0 = time.monotonic()
        check_at = t0 + wait_s
        around: dict[int, str] = {}  # parent -> why it was gone around
        moved_at: dict[int, float] = {}
        while True:
            missing = [p for p in parents if (step, p) not in self.mail.parts and p not in around]
            if not missing:
                break
            if self.mail.latest_step(step + 1) is not None:
                around.update((p, "the world moved on") for p in missing)
                break
            if time.monotonic() - t0 > HOLD_BOUND * wait_s:
                around.update((p, "held too long") for p in missing)
                break
            around.update((p, "gone") for p in missing if self.mail.gone(p))
            now = time.monotonic()
            if now >= check_at:
                made = self.moves_made(step)
                for p in missing:
                    if p in made:
                        moved_at.setdefault(p, now)
                grace = self.grace(wait_s)
                around.update((p, "moved, no part") for p in missing if p in moved_at and now - moved_at[p] >= grace)
                check_at = now + (grace if moved_at else wait_s)
            self.take_one(min(max(check_at - time.monotonic(), 0.001), IDLE_WAKE_S))  # any inbox item wakes it up
        gone_around = [p for p in parents if p in around]
        moves: dict[int, P.MoveMsg] = {}
        if gone_around:
            log.warning("robot %d: step %d: went around %s", self.robot, step,
                        ", ".join(f"{p} ({around[p]})" for p in gone_around))
            moves = {r: m for r, m in self.world_moves(step).items() if r in around}
        parts = {p: self.mail.parts[(step, p)] for p in parents if p not in around}
        token = token_of_parts(step, sched, self.robot, belief, vbin, parts, gone_around, moves, lo, hi)
        return token, gone_around, [p for p in gone_around if p in moves]

    def world_moves(self, step: int) -> dict[int, P.MoveMsg]:
        """The moves of ``step`` the world has, by robot (none when it does not answer, or is at
        another step)."""
        env = self.bus.query(P.key_moves_query(self.bus.run), P.SenseRequest(self.robot, step), P.MovesMsg,
                             timeout=1.0)
        return {} if env is None or env.msg.step != step else {m.robot: m for m in env.msg.moves}

    def moves_made(self, step: int) -> set[int]:
        """The robots whose move of ``step`` the world has."""
        return set(self.world_moves(step))

    def locate(self, step: int, order: list[int], me: int, t0: float,
               wait_s: float) -> tuple[int, P.TokenMsg | None, float] | P.TokenMsg:
        """Where the chain of ``step`` is: (the holder's index in the order, the token it received
        (None for the first robot), since when, by this clock), asking the robots before this one
        from the nearest back (each reply is bounded in time; a gone robot is not asked); or the
        token handed to this robot, when its predecessor says it has sent it."""
        timeout = min(max(wait_s / 2, 0.05), 1.0)
        for i in range(me - 1, -1, -1):
            r = order[i]
            if self.mail.gone(r):
                continue
            env = self.bus.query(P.key_held(self.bus.run, r), P.SenseRequest(self.robot, step), P.HeldMsg, timeout)
            rep = None if env is None else env.msg
            if rep is None or rep.step != step or rep.stage == 0:
                continue
            tok = rep.token
            if tok is not None and tok.order != order:
                continue
            since = time.monotonic() - rep.age_ms / 1e3
            if rep.stage == 2 and tok is not None and tok.to == order[i + 1]:
                return tok if i + 1 == me else (i + 1, tok, since)
            if rep.stage == 1 and (i == 0 or tok is not None):
                return i, (tok if i > 0 else None), since
        return 0, None, t0

    def take_over(self, step: int, order: list[int], j: int, me: int, held: P.TokenMsg | None, shape,
                  lo: float, hi: float) -> tuple[Token, list[int], list[int]]:
        """Plan on the input of ``order[j]`` (``held``) as if ``order[j:me]`` had not been there
        (what :meth:`token_for` returns; the move names both lists, so replay can rebuild the
        token), keeping clear of the moves they made, which the world has."""
        around = order[j:me]
        moves = {r: m for r, m in self.world_moves(step).items() if r in around}
        log.warning("robot %d: step %d: went around %s in the decision chain", self.robot, step, around)
        kept = [r for r in around if r in moves]
        return token_around(step, order, held, around, moves, shape, lo, hi), around, kept

    def resync(self, step: int, shape, config) -> tuple[Belief, int | None] | None:
        """The shared map and BIN after ``step``'s sensing, from the world (None: it is past that step)."""
        st = self.query_world(P.key_state(self.bus.run), P.SenseRequest(self.robot, step), P.StateMsg, "state")
        if st.step != step:
            return None  # the world moved on meanwhile
        log.warning("robot %d: resynchronised at step %d", self.robot, step)
        return resynced(st, self.robot, shape, config.bin)

    def hand_on(self, step: int, to: list[int], send: Callable[[], None]) -> None:
        """Call ``send()`` to hand this step's token or parts on to ``to``, through the decision-chain
        faults: dropped (one draw a step), or sent after the injected delay by :meth:`take_one`
        (delayed in transit: the move goes to the world meanwhile)."""
        f = self.faults
        if f.drop_token > 0 and rng_for(int(self.config.seed), step, self.robot, Purpose.FAULT).random() < f.drop_token:
            log.warning("robot %d: step %d: fault injection dropped the token to robot(s) %s", self.robot, step, to)
        elif f.delay_token_ms > 0:
            self.later.append((time.monotonic() + f.delay_token_ms / 1e3, send))
        else:
            send()

    def send_token(self, token: Token, succ: int) -> None:
        msg = token_to_msg(token, succ)

        def send() -> None:
            self.bus.publish(P.key_token(self.bus.run, self.robot, succ), msg)
            self.chain.handed_on(msg)
        self.hand_on(token.step, [succ], send)

    def send_parts(self, part: Part, step: int, children: list[int]) -> None:
        """Local chains: this decision's part to each robot that waits for it."""
        msgs = [(P.key_part(self.bus.run, self.robot, c), part_to_msg(part, step, c)) for c in children]

        def send() -> None:
            for key, msg in msgs:
                self.bus.publish(key, msg)
        if msgs:
            self.hand_on(step, children, send)

    def wait_for_recorder(self) -> None:
        """At the run's end: a recorder that went away (it is being restarted) fetches this robot's
        last messages from its caches, which go with its process; so wait for it, at most
        :data:`~swarm.net.transport.RECORDER_WAIT_S`, and a moment more once it is back."""
        if "recorder" not in self.mail.left:
            return
        log.warning("robot %d: waiting for the recorder to come back before leaving", self.robot)
        deadline = time.monotonic() + RECORDER_WAIT_S
        while "recorder" not in self.mail.present and time.monotonic() < deadline:
            self.take_one(0.05)
        if "recorder" in self.mail.present:
            time.sleep(RECORDER_SETTLE_S)

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> int:
        run = self.bus.run
        cfg = self.fetch_config()
        if cfg.nonce:
            self.bus.set_nonce(bytes(cfg.nonce))
        if not 0 <= self.robot < cfg.robots:
            raise RobotError(f"robot id {self.robot} is not in this run (robots 0..{cfg.robots - 1})")
        self.config = cfg
        shape = (cfg.height, cfg.width)
        self.bus.limits = P.Limits(shape, cfg.robots, cfg.steps)
        config = config_from_dict(cfg.params)
        planner = make_planner(cfg.algorithm, config)
        lo, hi = -config.bin.D, config.bin.B
        wait_s = max(cfg.deadline_s / 4, 0.05)
        self.bus.watch_liveliness(P.key_alive_all(run))
        self.bus.subscribe(P.key_step(run), P.StepMsg)
        self.bus.subscribe(P.key_sensed(run), P.SensedMsg)
        self.bus.subscribe(P.key_done(run), P.DoneMsg)
        self.bus.subscribe(P.key_end(run), P.EndMsg)
        self.bus.subscribe(P.key_token(run, "*", self.robot), P.TokenMsg, on=self.on_token)
        separation = planner.separation()  # None: the single chain
        reach = planner.token_reach() if separation is not None else None
        vbin_radius = None if reach is None else reach.patch
        if separation is not None:
            self.bus.subscribe(P.key_part(run, "*", self.robot), P.PartMsg)
        self.bus.serve(P.key_held(run, self.robot), self.on_held)
        self.bus.declare_alive(P.role_of_robot(self.robot))
        rx_before = self.bus.received()
        belief: Belief | None = None  # None: must resync before deciding
        heading: int | None = None
        memory: dict = {}
        prev_cell: tuple[int, int] | None = None
        step = 0
        while True:
            ev = self.pump(lambda: self.mail.done or self.mail.latest_step(step) or self.repeat_request(step),
                           f"step {step}")
            if ev is True:  # the world restarted and asks again for a step we decided: resend
                continue
            if isinstance(ev, P.DoneMsg) or ev.final:
                self.wait_for_recorder()
                return 0
            k = ev.step
            self.steps_seen += 1
            positions = np.array(ev.positions, dtype=np.int64)
            here = (int(positions[self.robot][0]), int(positions[self.robot][1]))
            alive = np.array(ev.alive, bool)
            if k != step and belief is not None:
                belief = None  # we fell behind: what we know is stale
            if not alive[self.robot]:  # the world counts us out this step; we rejoin later
                step, belief = k + 1, None
                continue
            t_start = time.perf_counter()
            # the world publishes the observations just before the event: normally they are here
            sensed = self.pump(lambda: self.mail.sensed.get(k) or self.mail.latest_step(k + 1),
                               f"the observations of step {k}")
            t_sensed = time.perf_counter()
            got = {o.robot: o for o in sensed.observations} if isinstance(sensed, P.SensedMsg) else {}
            if set(got) != {i for i in range(cfg.robots) if alive[i]} or got[self.robot].cell != here:
                log.warning("robot %d: the world moved on before it had step %d's observations: it sits the step "
                            "out", self.robot, k)
                step, belief = k + 1, None  # take the next event, and resync then
                continue
            if belief is None and k > 0:
                state = self.resync(k, shape, config)
                if state is None:
                    log.warning("robot %d: the world moved on while it resynchronised at step %d: it sits the "
                                "step out", self.robot, k)
                    step = k + 1
                    continue
                belief, heading = state
            else:
                if belief is None:
                    belief = Belief.empty(shape, config.bin)
                if prev_cell is not None:
                    d = heading_of((here[0] - prev_cell[0], here[1] - prev_cell[1]))
                    heading = d if d is not None else heading
                belief.apply_windows(*observation_windows(got[i] for i in sorted(got)))
                belief.update_bin()
            prev_cell = here
            t_merged = time.perf_counter()
            sched = schedule(positions, cfg.seed, k, alive, separation)
            order = sched.order
            if separation is None:
                token, around, kept = self.token_for(k, order, shape, lo, hi, wait_s)
            else:
                token, around, kept = self.parts_for(k, sched, belief, vbin_radius is not None, lo, hi, wait_s)
            t0 = time.perf_counter()
            ctx = DecisionContext(self.robot, k, cfg.seed, positions, belief, heading, memory, cfg.steps)
            decision = take_turn(planner, ctx, token)
            t_done = time.perf_counter()
            timing = {"sense": t_sensed - t_start, "exchange": t_merged - t_sensed, "token": t0 - t_merged,
                      "decide": t_done - t0}
            timing = {key: v * 1e3 for key, v in timing.items()}
            rx = self.bus.received()
            timing["rx_bytes"], timing["rx_msgs"] = rx[0] - rx_before[0], rx[1] - rx_before[1]
            rx_before = rx
            self.last_move = P.MoveMsg(self.robot, k, decision.next_cell(here), list(decision.path), timing,
                                       around, kept)
            # what the robots after it wait for goes first: once its move is at the world, a token or
            # part that has not come is lost (or a fault delays it), not on its way
            if separation is not None:
                self.send_parts(part_of(token, self.robot, here, vbin_radius), k, sched.children[self.robot])
            elif sched.children[self.robot]:
                self.send_token(token, sched.children[self.robot][0])
            self.bus.publish(P.key_move(run, self.robot), self.last_move)
            self.mail.forget_before(k + 1)
            self.chain.forget_before(k - 1)  # a peer may still ask about this step and the one before
            step = k + 1

    def repeat_request(self, step: int):
        """A restarted world re-announces the step it resumed at; if we already decided that
        step, our move may have been lost with the old world: send it again."""
        last = self.last_move
        if last is not None and last.step == step - 1 and step - 1 in self.mail.steps:
            del self.mail.steps[step - 1]
            self.bus.publish(P.key_move(self.bus.run, self.robot), last)
            return True
        return None


def main(connect: list[str], run: str, robot: int, timeout: float = 30.0, faults: Faults = Faults(),
         creds: Credentials | None = None) -> int:
    if not P.RUN_ID.match(run):
        raise RobotError(f"--run {run!r}: letters, digits, '-' and '_' only")
    try:
        bus = join(connect, run, P.role_of_robot(robot), creds, timeout_s=min(timeout, 10.0))
    except ConnectError as e:
        raise RobotError(str(e)) from None
    try:
        return RobotProcess(bus, robot, timeout, faults).run()
    except LaunchEnded as e:
        log.warning("robot %d: the launch ended (%s)", robot, e)
        return 0
    finally:
        bus.close()
