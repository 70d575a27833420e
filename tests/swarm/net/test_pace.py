"""Pace, not faults: the world's wait for a step's moves follows the swarm's measured pace, and
a robot waits for a predecessor that is alive and only slow instead of going around it (no bus:
stand-ins answer the queries)."""

from __future__ import annotations

import queue
import time
from types import SimpleNamespace

import pytest

from swarm.net import protocol as P
from swarm.net import robot as R
from swarm.net import supervisor as S
from swarm.net import world as W
from swarm.planners.config import PlannerConfig
from world.scenario import build_scenario

WAIT = 0.05  # the robots' wait (a quarter of a 0.2 s deadline)
SHAPE = (4, 4)


def test_the_move_wait_follows_the_pace_within_bounds() -> None:
    world = W.WorldProcess(SimpleNamespace(run="test", limits=None, nonce=None, signer=None), build_scenario(
        "random:12x10:seed=3", robots=3, steps=5, seed=1), "random", PlannerConfig(), deadline_s=1.0,
        start_timeout_s=60.0)
    assert world.move_wait_s() == W.START_DEADLINES * 1.0 + 3 * W.CAP_PER_ROBOT_S  # start-up: more room, bounded
    world.start_timeout_s = 3.0
    assert world.move_wait_s() == 3.0  # ... within the join timeout
    world.paces = [0.01, 0.02, 0.03]
    assert world.move_wait_s() == 1.0  # a fast swarm: the configured deadline
    world.paces = [0.4, 0.5, 9.0]
    assert world.move_wait_s() == W.PACE_FACTOR * 0.5  # a loaded machine: its measured pace
    world.paces = [20.0, 30.0]
    assert world.move_wait_s() == W.PACE_CAP_DEADLINES * 1.0 + 3 * W.CAP_PER_ROBOT_S  # never unbounded
    assert world.cap_s() < S.STALL_DEADLINES * 1.0 + S.STALL_PER_ROBOT_S * 3  # below the supervisor's stall limit


class Swarm:
    """What RobotProcess needs of a Bus for token_for: robot 0 holds its input (answering
    stage 1) until ``moved``; then its token is ``delivered`` or lost."""

    run = "test"

    def __init__(self, answers: bool = True) -> None:
        self.inbox: queue.Queue = queue.Queue()
        self.answers = answers
        self.t0 = time.monotonic()
        self.moved: float | None = None  # when robot 0 moves (s after t0), None: never
        self.asks = 0

    def publish(self, key, msg) -> None:
        pass

    def query(self, key: str, msg, expect: type, timeout: float = 2.0):
        now = time.monotonic() - self.t0
        if key == P.key_held(self.run, 0):
            self.asks += 1
            return SimpleNamespace(msg=P.HeldMsg(0, 0, 1, now * 1e3)) if self.answers else None
        if key == P.key_moves_query(self.run):
            moves = [P.MoveMsg(0, 0, (0, 1), [])] if self.moved is not None and now >= self.moved else []
            return SimpleNamespace(msg=P.MovesMsg(0, moves))
        return None


def robot_1(bus: Swarm) -> R.RobotProcess:
    r = R.RobotProcess(bus, 1)
    r.mail.present |= {P.role_of_robot(0), P.role_of_robot(1)}
    return r


def deliver_later(robot: R.RobotProcess, after: float) -> None:
    import threading

    def put():
        time.sleep(after)
        robot.mail.tokens[(0, 1)] = P.TokenMsg(0, 1, [0, 1], [(0, 0, 1)], [])
    threading.Thread(target=put, daemon=True).start()


def test_a_slow_live_holder_is_waited_for_and_asked_again() -> None:
    bus = Swarm()
    robot = robot_1(bus)
    deliver_later(robot, 8 * WAIT)  # far past the old wait_s, well within the bound
    token, around, kept = robot.token_for(0, [0, 1], SHAPE, -1.0, 1.0, WAIT)
    assert around == [] and kept == [] and token.decided == {0: (0, 1)}
    assert 2 <= bus.asks <= 8  # asked again, with a backoff


def test_a_holder_that_moved_without_its_token_is_gone_around() -> None:
    bus = Swarm()
    bus.moved = 0.0  # a fault dropped its token: it moved, and never hands it on
    robot = robot_1(bus)
    t = time.monotonic()
    token, around, kept = robot.token_for(0, [0, 1], SHAPE, -1.0, 1.0, WAIT)
    took = time.monotonic() - t
    assert around == [0] and kept == [0] and token.decided == {0: (0, 1)}
    assert WAIT <= took < 4 * WAIT


def test_a_gone_holder_is_gone_around_and_a_mute_live_one_waited_for() -> None:
    bus = Swarm(answers=False)  # frozen, or too loaded to answer in time: waited for until it goes
    robot = robot_1(bus)
    import threading

    def leave():
        time.sleep(6 * WAIT)
        robot.mail.present.discard(P.role_of_robot(0))
        robot.mail.left.add(P.role_of_robot(0))
    threading.Thread(target=leave, daemon=True).start()
    t = time.monotonic()
    token, around, kept = robot.token_for(0, [0, 1], SHAPE, -1.0, 1.0, WAIT)
    assert around == [0] and kept == [] and time.monotonic() - t >= 6 * WAIT


def test_every_wait_is_bounded() -> None:
    bus = Swarm()  # answers, holds its input, never moves
    robot = robot_1(bus)
    t = time.monotonic()
    _, around, _ = robot.token_for(0, [0, 1], SHAPE, -1.0, 1.0, WAIT)
    took = time.monotonic() - t
    assert around == [0] and R.HOLD_BOUND * WAIT <= took < (R.HOLD_BOUND + 2 * R.ASK_MAX) * WAIT


def test_a_world_that_moved_on_ends_the_wait() -> None:
    bus = Swarm()
    robot = robot_1(bus)
    robot.mail.steps[1] = P.StepMsg(1, [(0, 0), (0, 1)], [True, True], 0.0, False, [])
    t = time.monotonic()
    _, around, _ = robot.token_for(0, [0, 1], SHAPE, -1.0, 1.0, WAIT)
    assert around == [0] and time.monotonic() - t < 3 * WAIT


def test_the_grace_for_a_trailing_token_grows_with_the_swarm() -> None:
    """A token may trail its sender's move a tenth of the deadline in a small swarm; in a large
    one (a hundred processes on two cores) 10 ms a robot, twice that in the first two steps."""
    wait = 0.25  # a quarter of the default 1 s deadline
    robot = robot_1(Swarm())
    robot.config = SimpleNamespace(robots=4)
    assert robot.grace(wait) == R.MOVED_GRACE * wait
    robot.config = SimpleNamespace(robots=128)
    assert robot.grace(wait) == pytest.approx(2 * R.GRACE_PER_ROBOT * 128)
    robot.steps_seen = 3
    assert robot.grace(wait) == pytest.approx(R.GRACE_PER_ROBOT * 128)
