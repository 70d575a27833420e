"""`swarm world`: the world process owns the ground truth and drives the steps.

It serves the run config, the shared state and the moves of the current step so far; senses for
every robot and publishes all the observations of a step in one message; collects the moves of
the robots that are present; arbitrates (world.model.World); and publishes the next step event.
At the end it publishes the run result. It never decides anything for a robot.

Faults. A robot is *present* while its liveliness token is up. One that disappears (killed,
frozen past its lease) is counted out from the next step: its body keeps its cell, its path
stays put. One that comes back (resumed, restarted) is counted in again and resynchronises
from the world's copy of the shared belief -- the world applies every observation itself, so
its copy is exactly the robots'. A robot that never comes back ends its path with ``died_at``.
A present robot whose move misses the step deadline stays where it is for that step; the
deadline follows the swarm's pace (:meth:`WorldProcess.move_wait_s`), so a loaded machine is
waited for rather than taken for a faulty one. With
``snapshot`` the world writes its state after every step's sensing; a restarted world resumes
from it (``resume``) and re-announces that step.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from swarm.net import protocol as P
from swarm.core.belief import Belief
from swarm.core.geometry import last_heading, window_slices
from swarm.planners.config import PlannerConfig, config_to_dict
from swarm.core.result import RunResult
from world.scenario import Scenario
from swarm.net.credentials import Credentials
from swarm.net.snapshot import Snapshot, SnapshotError
from swarm.net.transport import RECORDER_SETTLE_S, RECORDER_WAIT_S, Bus, ConnectError, join
from world.model import World

log = logging.getLogger(__name__)

RESUME_SETTLE_S = 0.5  # a resumed world first hears which robots are still there
# The wait for a step's moves follows the swarm's pace (a loaded machine is slow, not faulty):
PACE_STEPS = 9  # the recent steps whose median duration sets the pace ...
PACE_FACTOR = 4.0  # ... the wait is this many of them, never less than the configured deadline ...
PACE_CAP_DEADLINES = 8.0  # ... nor more than this many deadlines (below the supervisor's stall limit) ...
LINGER_S, LINGER_PER_ROBOT_S = 0.2, 0.005  # after the result, before closing: 0.84 s at 128 robots
CAP_PER_ROBOT_S = 0.1  # ... plus this per robot: the paper's chain has a hop per robot (12.8 s more at 128)
START_DEADLINES = 8.0  # the first step a world process runs (imports, first decisions, resyncs)
# A recorded run also carries the shared state every KEYFRAME_EVERY steps and right after a
# recorder came back: where `swarm replay --verify` picks up again after a gap in a recording.
KEYFRAME_EVERY = 25


class WorldError(RuntimeError):
    """The run cannot go on (robots did not join); published as a failed done message."""


class WorldProcess:
    """The world of one run on the bus: the ground truth (world.model.World), the queryables
    robots sense and resynchronise through, and the step loop."""

    def __init__(self, bus: Bus, scenario: Scenario, algorithm: str, config: PlannerConfig,
                 deadline_s: float = 30.0, start_timeout_s: float = 60.0, snapshot: str | None = None) -> None:
        self.bus, self.scenario, self.algorithm = bus, scenario, algorithm
        self.deadline_s, self.start_timeout_s = deadline_s, start_timeout_s
        self.snapshot = Snapshot(Path(snapshot)) if snapshot else None
        grid = scenario.grid
        self.world = World(grid.obstacles, scenario.targets, scenario.starts)
        self.n = scenario.robots
        self.shape = grid.obstacles.shape
        self.config = config
        bus.limits = P.Limits(self.shape, self.n, scenario.steps)
        self.config_msg = P.RunConfig(grid.source, grid.height, grid.width, self.n, scenario.steps, scenario.seed,
                                      algorithm, [(int(r), int(c)) for r, c in scenario.starts],
                                      config_to_dict(config), deadline_s, bus.nonce or b"")
        self.step = 0
        self.observations: dict[int, P.ObservationMsg] = {}
        self.state_msg: P.StateMsg | None = None
        self._lock = threading.Lock()  # queries arrive on zenoh threads
        self.moves: dict[int, P.MoveMsg] = {}  # the current step's moves so far (the moves queryable reads it)
        self._served: set[tuple[int, int]] = set()  # (step, robot: its move; -1: the state) of replies served
        self._to_serve: list[tuple[str, P.MoveMsg | P.StateMsg]] = []  # ... not yet published (key, message)
        self.present: set[int] = set()  # robots whose liveliness token is up
        self.roles: set[str] = set()
        self.recorded = False  # a recorder has been seen
        self.recorder_waited_out = False  # it waited the whole RECORDER_WAIT_S for this absence of it
        self.keyframe_due = False  # publish the state at the next step (a recorder came back)
        self.belief = Belief.empty(self.shape, config.bin)
        self.paths = [[(int(r), int(c))] for r, c in scenario.starts]
        self.absent_since: dict[int, int] = {}
        self.coverage: list[float] = []
        self.timing: list[dict[str, float]] = []
        self.paces: list[float] = []  # how long the last PACE_STEPS steps' moves took to come in (s)

    # -- queryables (zenoh threads) ----------------------------------------------------------
    def on_config(self, query: zenoh.Query) -> None:
        self.bus.reply(query, self.config_msg)

    def on_moves(self, query: zenoh.Query) -> None:
        """A robot that goes around others in the decision chain fetches the moves they made. A
        reply is not a published sample (a recorder never sees it), so each move in it is also
        published, once."""
        env = self.bus.request(query)
        if env is None or P.robot_of_role(env.sender) is None:
            return
        step = env.msg.step
        with self._lock:
            moves = sorted((m for m in self.moves.values() if m.step == step), key=lambda m: m.robot)
        self.bus.reply(query, P.MovesMsg(step, moves))
        for m in moves:
            self.serve_once((m.step, m.robot), P.key_move_served(self.bus.run, m.robot), m)

    def serve_once(self, what: tuple[int, int], key: str, msg: P.MoveMsg | P.StateMsg) -> None:
        """Queue a served reply for publishing, the first time it is served (zenoh threads)."""
        with self._lock:
            if what not in self._served:
                self._served.add(what)
                self._to_serve.append((key, msg))

    def publish_served(self) -> None:
        """Publish the replies served since the last call (main thread: the bus's encoder is not
        shared with zenoh's threads)."""
        with self._lock:
            pending, self._to_serve = self._to_serve, []
        for key, msg in pending:
            self.bus.publish(key, msg)

    def on_state(self, query: zenoh.Query) -> None:
        env = self.bus.request(query)
        if env is None or P.robot_of_role(env.sender) is None:
            return
        with self._lock:
            st = self.state_msg
        if st is not None:
            self.bus.reply(query, st)
            self.serve_once((st.step, -1), P.key_state_served(self.bus.run), st)

    # -- the steps -----------------------------------------------------------------------------
    def sense_all(self, record: bool = True) -> None:
        """Sense for every present robot; the world's own belief takes the same observations."""
        self.world.alive[:] = [i in self.present for i in range(self.n)]
        obs = {}
        for o in self.world.sense_all(self.step):
            rs, cs = window_slices(self.shape, o.cell)
            obs[o.robot] = P.ObservationMsg(o.robot, o.step, o.cell, (rs.start, rs.stop, cs.start, cs.stop),
                                            [bool(x) for x in o.obstacles.ravel()], list(o.targets))
            if record:
                self.belief.apply(o)
        if record:
            self.belief.update_bin()
            self.coverage.append(self.world.coverage())
        state = P.StateMsg(self.step, P.pack_bool_grid(self.belief.searched), P.pack_bool_grid(self.belief.obstacle),
                           P.pack_float_grid(self.belief.Q), self.headings())
        with self._lock:
            self.observations, self.state_msg, self.moves = obs, state, {}
            # a reply is served for the step it was read at, at most a step late: older marks go
            self._served = {w for w in self._served if w[0] >= self.step - 1}
        if self.recorded and (self.keyframe_due or self.step % KEYFRAME_EVERY == 0):
            self.keyframe_due = False
            self.serve_once((self.step, -1), P.key_state_served(self.bus.run), state)

    def headings(self) -> list[int]:
        """Each robot's heading of its last real move (-1: none yet), for resynchronising robots."""
        return [-1 if (h := last_heading(p)) is None else h for p in self.paths]

    def publish_step(self, final: bool, refused: list[tuple[int, str]]) -> None:
        """Every robot's observation of the step (just before: a robot that has the event has
        them too, the session keeps the order), then the step event."""
        if not final:
            self.bus.publish(P.key_sensed(self.bus.run),
                             P.SensedMsg(self.step, [self.observations[i] for i in sorted(self.observations)]))
        self.bus.publish(P.key_step(self.bus.run), P.StepMsg(
            self.step, [(int(r), int(c)) for r, c in self.world.positions], [bool(a) for a in self.world.alive],
            self.coverage[-1], final, refused))

    def note_liveliness(self, key: str, alive: bool) -> None:
        role = key.rsplit("/", 1)[-1]
        (self.roles.add if alive else self.roles.discard)(role)
        if alive and role == "recorder":
            self.keyframe_due = self.recorded  # back after an absence
            self.recorded, self.recorder_waited_out = True, False
        robot = P.robot_of_role(role)
        if robot is None or not 0 <= robot < self.n:
            return
        if alive and robot not in self.present:
            self.present.add(robot)
            if robot in self.absent_since:
                log.warning("robot %d is back at step %d", robot, self.step)
                del self.absent_since[robot]
        elif not alive and robot in self.present:
            self.present.discard(robot)
            self.absent_since.setdefault(robot, self.step)
            log.warning("robot %d is gone at step %d", robot, self.step)

    def drain(self, timeout: float) -> P.MoveMsg | None:
        """Handle one inbox item: liveliness changes are noted, moves are returned."""
        self.publish_served()
        try:
            item = self.bus.inbox.get(timeout=timeout)
        except queue.Empty:
            return None
        if item.alive is not None:
            self.note_liveliness(item.key, item.alive)
            return None
        msg = item.env.msg if item.env else None
        return msg if isinstance(msg, P.MoveMsg) else None

    def wait_for_recorder(self) -> bool:
        """If the run's recorder is away (restarting), wait for it, at most
        :data:`~swarm.net.transport.RECORDER_WAIT_S` an absence, so that it can still fetch every
        step it missed (before a step, and before the world exits). Whether it waited and the
        recorder came back."""
        if not self.recorded or "recorder" in self.roles or self.recorder_waited_out:
            return False
        log.warning("step %d: waiting for the recorder to come back", self.step)
        deadline = time.monotonic() + RECORDER_WAIT_S
        while "recorder" not in self.roles and time.monotonic() < deadline:
            self.drain(0.02)
        if "recorder" not in self.roles:
            self.recorder_waited_out = True
            log.warning("step %d: the recorder is still away: going on without it", self.step)
            return False
        return True

    def wait_for_robots(self) -> None:
        deadline = time.monotonic() + self.start_timeout_s
        while len(self.present) < self.n:
            left = deadline - time.monotonic()
            if left <= 0:
                missing = sorted(set(range(self.n)) - self.present)
                secured = " or refused by it (no certificate of this run's CA)" if self.bus.signer else ""
                raise WorldError(f"robots never joined within {self.start_timeout_s:.0f} s: "
                                 + ", ".join(P.role_of_robot(i) for i in missing)
                                 + f" (not started, unable to reach the router{secured})")
            self.drain(min(left, 0.5))

    def move_wait_s(self) -> float:
        """How long a step waits for its moves: the configured deadline, or ``PACE_FACTOR`` times
        the median of the recent steps' durations when the swarm runs slower than that (a loaded
        machine), at most :meth:`cap_s`; the first step this process runs (start-up, a resume)
        gets ``START_DEADLINES`` and the per-robot allowance, within the join timeout."""
        if not self.paces:
            return max(self.deadline_s, min(START_DEADLINES * self.deadline_s + self.per_robot_s(),
                                            self.start_timeout_s))
        pace = PACE_FACTOR * float(np.median(self.paces))
        return max(self.deadline_s, min(pace, self.cap_s()))

    def per_robot_s(self) -> float:
        return CAP_PER_ROBOT_S * self.n

    def cap_s(self) -> float:
        """The longest a step waits for its moves: ``PACE_CAP_DEADLINES`` deadlines, and
        ``CAP_PER_ROBOT_S`` more per robot (within the supervisor's stall limit, 10 deadlines and
        0.25 s per robot)."""
        return PACE_CAP_DEADLINES * self.deadline_s + self.per_robot_s()

    def collect_moves(self) -> dict[int, P.MoveMsg]:
        """Moves of the robots counted in this step, until all are in or the wait
        (:meth:`move_wait_s`) passes. A robot that goes away is not waited for; the robots after
        it in the decision chain then go around it, and get a fresh deadline to do so (within
        the cap)."""
        moves = self.moves  # shared with the moves queryable: written under the lock
        counted = {i for i in range(self.n) if self.world.alive[i]}
        wait = self.move_wait_s()
        start = time.monotonic()
        deadline = start + wait
        cap = start + max(wait, self.cap_s())
        present = counted & self.present
        while not counted & self.present <= set(moves):
            now = time.monotonic()
            if not counted & self.present >= present:  # someone went away mid-step
                deadline = max(deadline, min(now + self.deadline_s, cap))
            present = counted & self.present
            left = deadline - now
            if left <= 0:
                late = sorted(counted & self.present - set(moves))
                log.warning("step %d: no move from robots %s within %.2f s: they stay", self.step, late,
                            now - start)
                break
            m = self.drain(min(left, 0.05))
            if m is not None and m.step == self.step and m.robot in counted:
                with self._lock:
                    moves[m.robot] = m
        self.paces = (self.paces + [time.monotonic() - start])[-PACE_STEPS:]
        return {i: m for i, m in moves.items() if i in self.present}

    def result(self) -> RunResult:
        """The run result; a robot still absent at the end died at the step it went away."""
        grid = self.scenario.grid
        died = dict(self.absent_since)
        paths = [p[: died[i] + 1] if i in died else p for i, p in enumerate(self.paths)]
        return RunResult(grid.source, grid.height, grid.width, self.algorithm, self.scenario.seed, self.scenario.steps,
                         paths, [(int(r), int(c)) for r, c in self.scenario.targets], int(self.world.found.sum()),
                         self.coverage, died)

    # -- snapshots -----------------------------------------------------------------------------
    def save(self) -> None:
        """Write what a restarted world resumes from (swarm.net.snapshot): the state, and this
        step's record of the paths, the coverage and the timing."""
        if self.snapshot is None:
            return
        state = {"step": self.step, "positions": self.world.positions.tolist(),
                 "searched": P.pack_bool_grid(self.world.searched), "found": self.world.found.tolist(),
                 "absent_since": {str(k): v for k, v in self.absent_since.items()},
                 "q": P.pack_float_grid(self.belief.Q), "known": P.pack_bool_grid(self.belief.searched),
                 "known_obstacle": P.pack_bool_grid(self.belief.obstacle)}
        record = {"step": self.step, "cells": [p[-1] for p in self.paths], "coverage": self.coverage[-1],
                  "timing": self.timing[-1] if self.step > 0 else None}
        self.snapshot.save(state, record)

    def load(self) -> bool:
        """Resume from the snapshot; False when there is none."""
        try:
            saved = self.snapshot.load() if self.snapshot is not None else None
        except SnapshotError as e:
            raise WorldError(f"cannot resume: {e}") from None
        if saved is None:
            return False
        doc, records = saved
        self.step = int(doc["step"])
        self.world.positions[:] = np.array(doc["positions"], dtype=np.int64)
        self.paths = [[tuple(r["cells"][i]) for r in records] for i in range(self.n)]
        self.coverage = [r["coverage"] for r in records]
        self.timing = [r["timing"] for r in records[1:]]
        self.world.searched[:] = P.unpack_bool_grid(doc["searched"], self.shape)
        self.world.found[:] = np.array(doc["found"], bool)
        self.absent_since = {int(k): int(v) for k, v in doc["absent_since"].items()}
        self.belief = Belief(P.unpack_bool_grid(doc["known"], self.shape),
                             P.unpack_bool_grid(doc["known_obstacle"], self.shape),
                             P.unpack_float_grid(doc["q"], self.shape, -self.config.bin.D, self.config.bin.B),
                             self.config.bin)
        log.warning("world resumed at step %d from %s", self.step, self.snapshot.path)
        return True

    # -- the run -------------------------------------------------------------------------------
    def run(self, resume: bool = False) -> RunResult:
        """Serve, wait for the robots (or resume), then step until the budget; publishes the result."""
        run = self.bus.run
        self.bus.watch_liveliness(P.key_alive_all(run))
        self.bus.subscribe(P.key_move(run), P.MoveMsg)
        self.bus.serve(P.key_config(run), self.on_config)
        self.bus.serve(P.key_moves_query(run), self.on_moves)
        self.bus.serve(P.key_state(run), self.on_state)
        self.bus.declare_alive("world")
        resumed = resume and self.load()
        if resumed:
            settle = time.monotonic() + RESUME_SETTLE_S
            while time.monotonic() < settle:
                self.drain(0.05)
            for i in range(self.n):  # who is there now decides; the snapshot knows since when not
                if i in self.present:
                    self.absent_since.pop(i, None)
                else:
                    self.absent_since.setdefault(i, self.step)
            self.sense_all(record=False)  # re-announce the step it was at
        else:
            self.wait_for_robots()
            self.sense_all()
            self.save()
        refused: list[tuple[int, str]] = []
        while True:
            final = self.step >= self.scenario.steps
            self.wait_for_recorder()
            t_step = time.perf_counter()
            self.publish_step(final, refused)
            if final:
                break
            moves = self.collect_moves()
            t_moves = time.perf_counter()
            arb = self.world.arbitrate({i: m.cell for i, m in moves.items()})
            refused = arb.refused
            for rid, reason in refused:
                log.warning("step %d: refused the move of robot %d (%s)", self.step, rid, reason)
            for i in range(self.n):
                self.paths[i].append((int(arb.positions[i][0]), int(arb.positions[i][1])))
            self.step += 1
            self.sense_all()
            self.timing.append(step_timing(moves, t_step, t_moves, time.perf_counter()))
            self.save()
        result = self.result()
        self.bus.publish(P.key_done(run), P.DoneMsg(result.to_json(), timing=self.timing))
        if self.wait_for_recorder():  # a recorder restarted at the very end: let it fetch the last steps
            time.sleep(RECORDER_SETTLE_S)
        return result


def step_timing(moves: dict[int, P.MoveMsg], t_step: float, t_moves: float, t_end: float) -> dict[str, float]:
    """One step's latency split: the slowest robot per phase, the chain, the world's move."""
    out = {k: max((m.timing.get(k, 0.0) for m in moves.values()), default=0.0) for k in P.MoveMsg.TIMING_KEYS}
    for k in P.RX:  # and what the robots received in the step, on average
        out[f"{k}_mean"] = float(np.mean([m.timing.get(k, 0.0) for m in moves.values()])) if moves else 0.0
    out["step_ms"] = (t_end - t_step) * 1e3
    out["move_ms"] = (t_end - t_moves) * 1e3
    # The decision chain: from the first decision to the last move, i.e. what remains.
    out["chain_ms"] = max(out["step_ms"] - out["move_ms"] - out["sense"] - out["exchange"], 0.0)
    return out


def main(connect: list[str], run: str, scenario: Scenario, algorithm: str, config: PlannerConfig,
         deadline_s: float = 30.0, start_timeout_s: float = 60.0, snapshot: str | None = None,
         resume: bool = False, creds: Credentials | None = None, nonce: bytes | None = None) -> int:
    try:
        bus = join(connect, run, "world", creds, nonce)
    except ConnectError as e:
        log.error("%s", e)
        return 1
    try:
        WorldProcess(bus, scenario, algorithm, config, deadline_s, start_timeout_s, snapshot).run(resume)
        code = 0
    except WorldError as e:
        log.error("%s", e)
        bus.publish(P.key_done(run), P.DoneMsg({}, ok=False, reason=str(e)))
        code = 1
    try:
        # let the last message leave before the session closes: the result grows with the swarm
        time.sleep(min(LINGER_S + LINGER_PER_ROBOT_S * scenario.robots, 1.0))
    finally:
        bus.close()
    return code
