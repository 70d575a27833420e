"""The world process's bookkeeping of replies it served on request (no bus: a stand-in records
what would be published)."""

from swarm.net import protocol as P
from swarm.planners.config import PlannerConfig
from world.scenario import build_scenario
from swarm.net.world import WorldProcess


class Published:
    """What WorldProcess needs of a Bus here: a run name, settable limits, publish."""

    run = "test"
    limits = None
    nonce = None
    signer = None

    def __init__(self) -> None:
        self.sent: list[tuple[str, object]] = []

    def publish(self, key: str, msg: object) -> None:
        self.sent.append((key, msg))


def serve_current(world: WorldProcess, robot: int) -> None:
    """As the moves queryable does with each move it served."""
    move = world.moves.setdefault(robot, P.MoveMsg(robot, world.step, (0, 0), []))
    world.serve_once((move.step, move.robot), P.key_move_served(world.bus.run, robot), move)


def test_a_served_reply_is_published_once_and_the_marks_do_not_pile_up() -> None:
    bus = Published()
    world = WorldProcess(bus, build_scenario("random:12x10:seed=3", robots=3, steps=50, seed=1), "random",
                         PlannerConfig())
    world.present = {0, 1, 2}
    for step in range(40):
        world.step = step
        world.sense_all()
        serve_current(world, step % 3)
        serve_current(world, step % 3)  # a second query for the same reply: not published again
        world.publish_served()
        assert len(world._served) <= 2 * 2  # this step's and the last one's (a reply read just before)
    assert [(m.step, m.robot) for _, m in bus.sent] == [(s, s % 3) for s in range(40)]
    late = P.MoveMsg(0, 39, (0, 0), [])  # step 39's, read by a query thread just before the world moves on
    world.step = 40
    world.sense_all()
    world.serve_once((late.step, late.robot), P.key_move_served(bus.run, 0), late)
    world.publish_served()
    assert len(bus.sent) == 40  # already served at step 39: not published a second time
