"""`swarm view` (started by `swarm launch --foxglove`): the run, live, on a Foxglove WebSocket server.

The viewer only subscribes, like the recorder, and only to what it draws: the world's events
always, the moves and the tokens only while a client wants what they carry (a planned path, a
VBIN, a binswarm plan). Its subscriptions deliver into Zenoh ring channels (no Python callback
on Zenoh's threads): a viewer that falls behind loses its oldest samples, never slows the router
or the swarm. One thread drains them in the order the router stamped them, validates each
message (swarm.net.protocol: run, nonce, sender, limits) and feeds the scene (swarm.net.scene),
whose messages go to a foxglove-sdk WebSocket server. The SDK keeps a bounded backlog per client
and drops a slow client's oldest messages, so a slow Foxglove app cannot slow the viewer either.
A client that subscribes to the map or the events gets the map and the run's first line again
at once (they are sent only at the start otherwise), and the moves and tokens are followed as
soon as a client wants them. It draws at most ``FPS`` steps a second (``--fps``): the steps
between are taken into the coverage, the BIN and the trails but not drawn, and their moves are
not even decoded. The viewer ends shortly after the run's result (so that a client gets the
end), or on SIGTERM.
"""

from __future__ import annotations

import json
import logging
import signal
import threading
import time
from typing import Any

import foxglove
import zenoh
from foxglove.websocket import ServerListener

from swarm.net import protocol as P
from swarm.net.children import EXIT_CANNOT_SERVE
from swarm.net.credentials import Credentials
from swarm.net.scene import TOPIC_EVENTS, TOPIC_MAP, TOPIC_ROBOTS, TOPICS, Out, Scene, SceneChannels, topic_vbin
from swarm.net.transport import ConnectError, DropLog, open_session
from swarm.planners.config import config_from_dict
from world.maps import load_map

log = logging.getLogger(__name__)

FPS = 5.0  # steps drawn a second at most: enough to watch, and what a 32-robot swarm can spare (README)
SAMPLES = 4096  # ring capacity: a few steps of a large swarm's traffic (a token each robot)
PRESENCE = 512
IDLE_S = 0.04  # a live view 40 ms late is still live; polling faster costs CPU the swarm needs
FLUSH_S = 0.3  # after the last draw: the server's time to send what it queued
CHECK_S = 0.2  # how often the viewer looks at what its clients subscribe to
LEARN_STEPS = 3  # tokens are read for this many steps at least, to learn what they carry
LEAVE_SLACK_S = 0.5  # a leave is drawn this long after it came (see Viewer.on_presence)
DRAIN_AFTER_DONE_S = 0.5  # after the run's result: the last leaves, then the viewer ends
DRAWN = (P.StepMsg, P.SensedMsg, P.MoveMsg, P.TokenMsg, P.DoneMsg)


def merged(outs: list[Out]) -> list[Out]:
    """Runs of robots' scene updates as one (entities and deletions in order, the last time):
    a pump that drew every robot's move sends one message, not one a robot."""
    out: list[Out] = []
    for o in outs:
        prev = out[-1] if out else None
        if prev is not None and o.topic == prev.topic == TOPIC_ROBOTS:
            out[-1] = Out(TOPIC_ROBOTS, o.t, prev.msg.then(o.msg))
        else:
            out.append(o)
    return out


def arrival(sample: zenoh.Sample) -> int:
    """The router's timestamp of a sample (it stamps every one it routes), 0 if none."""
    ts = sample.timestamp
    return 0 if ts is None else ts.get_time_as_ntp64()


class Subscriptions(ServerListener):
    """What the clients subscribe to, as it changes (the SDK calls these on its own threads): the
    topics a new subscriber should get again (the map, the run's first line: sent once at the
    start otherwise), and a flag to follow the moves and tokens at once, not at the next check."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.resend: set[str] = set()
        self.changed = threading.Event()

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.resend.add(channel.topic)
        self.changed.set()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        self.changed.set()

    def take(self) -> set[str]:
        with self.lock:
            topics, self.resend = self.resend, set()
        return topics


class Viewer:
    """A run's bus traffic, drawn: :meth:`listen`, then :meth:`run_loop` until done or stopped."""

    def __init__(self, session: zenoh.Session, run: str, scene: Scene, channels: SceneChannels,
                 subscriptions: Subscriptions, limits: P.Limits, nonce: bytes | None = None) -> None:
        self.session, self.run, self.scene, self.channels = session, run, scene, channels
        self.limits, self.nonce = limits, nonce
        self.drops = DropLog("viewer")
        self.handles: list[Any] = []
        self.world: Any = None  # the world's events: always followed
        self.followed: dict[str, Any] = {}  # "moves", "tokens" -> their ring, while wanted (follow)
        self.checked_at = 0.0
        self.stop = threading.Event()
        self.messages = 0
        self.outs: list[Out] | None = None  # what a pump draws, logged at its end
        self.leaves: list[tuple[float, int, str]] = []  # (when it came, its time, role), not drawn yet
        self.done_at: float | None = None
        self.subscriptions = subscriptions
        self.first_line: list[Out] = []  # the run's first line, for a client that subscribes to the events later

    def ring(self, key: str) -> Any:
        return self.session.declare_subscriber(key, zenoh.handlers.RingChannel(SAMPLES))

    def listen(self) -> None:
        """Subscribe to what the scene draws only: the world's step, sensed and done events
        always; the robots' moves and their tokens (a VBIN each, the bulk of the traffic) while
        a client wants what they draw (:meth:`follow`)."""
        self.world = self.ring(f"{P.root(self.run)}/world/*")  # step, sensed, done (not the served copies)
        self.presence = self.session.liveliness().declare_subscriber(
            P.key_alive_all(self.run), zenoh.handlers.RingChannel(PRESENCE), history=True)
        self.handles += [self.world, self.presence]
        self.follow()
        self.handles.append(self.session.liveliness().declare_token(P.key_alive(self.run, "viewer")))

    def follow(self) -> None:
        """Subscribe to the moves and tokens while wanted, drop them when not: the router then
        forwards none to the viewer."""
        for name, key, wanted in (("moves", P.key_move(self.run, "*"), self.channels.wanted(TOPIC_ROBOTS)),
                                  ("tokens", P.key_token(self.run, "*", "*"), self.tokens_wanted())):
            ring = self.followed.get(name)
            if wanted and ring is None:
                self.followed[name] = self.ring(key)
            elif not wanted and ring is not None:
                ring.undeclare()
                del self.followed[name]

    def tokens_wanted(self) -> bool:
        """Tokens are drawn when a client subscribes to a VBIN, or to the robots in a run whose
        tokens carry binswarm plans; until every robot's VBIN channel exists (its first token
        makes it), they are read to learn what they carry."""
        n = self.scene.robots
        vbins = [topic_vbin(k) for k in range(n)]
        learning = n == 0 or (self.scene.step < LEARN_STEPS and not self.scene.planned
                              and not all(v in self.channels.channels for v in vbins))
        return (learning or any(self.channels.wanted(v) for v in vbins if v in self.channels.channels)
                or (self.scene.planned and self.channels.wanted(TOPIC_ROBOTS)))

    def draw(self, outs: list[Out]) -> None:
        """Queue for the end of the pump (:func:`merged`), or log at once outside one."""
        if self.outs is not None:
            self.outs += outs
        else:
            for o in outs:
                self.channels.log(o)

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if not self.scene.framed and (key.endswith("/move") or ("/token/" in key and not self.scene.planned)):
            return  # of a step not drawn (the frame rate): nothing of it would be
        payload = sample.payload.to_bytes()
        try:
            env = P.decode(payload, self.run, key, self.limits, DRAWN, nonce=self.nonce)
        except P.ProtocolError as e:
            self.drops.drop(key, payload, e)
            return
        t, m = time.time_ns(), env.msg
        self.messages += 1
        if isinstance(m, P.StepMsg):
            self.draw(self.scene.on_step(t, m))
        elif isinstance(m, P.SensedMsg):
            self.draw(self.scene.on_targets(t, [c for o in m.observations for c in o.targets]))
        elif isinstance(m, P.MoveMsg):
            self.draw(self.scene.on_move(t, m))
        elif isinstance(m, P.TokenMsg):
            self.draw(self.scene.on_token(t, m))
        elif isinstance(m, P.DoneMsg):
            self.draw(self.scene.on_done(t, m))
            self.done_at = self.done_at or time.monotonic()

    def on_presence(self, sample: zenoh.Sample) -> None:
        """A join is drawn at once (it precedes what the joiner says); a leave a moment later: a
        robot quits on the final step, and its token can go before that step's sample comes (two
        channels, no common order), so only then is it known whether the run had ended."""
        role = str(sample.key_expr).rsplit("/", 1)[-1]
        if role == "viewer":
            return
        if sample.kind == zenoh.SampleKind.PUT:
            self.draw(self.scene.on_presence(time.time_ns(), role, True))
        else:
            self.leaves.append((time.monotonic(), time.time_ns(), role))

    def draw_leaves(self, older_than: float) -> None:
        due = [leave for leave in self.leaves if leave[0] <= older_than]
        self.leaves = [leave for leave in self.leaves if leave[0] > older_than]
        for _, t, role in due:
            self.draw(self.scene.on_presence(t, role, False))

    def pump(self) -> int:
        """Draw what has come (liveliness first: a join precedes what the joiner says), and the
        leaves that are due; how many samples came."""
        while (sample := self.presence.try_recv()) is not None:
            self.on_presence(sample)
        batch = [s for ring in [self.world, *self.followed.values()] for s in iter(ring.try_recv, None)]
        batch.sort(key=arrival)  # the order the router saw them in (a step's moves before the next step)
        self.outs = []
        for sample in batch:
            self.on_sample(sample)
        self.draw_leaves(time.monotonic() - LEAVE_SLACK_S)
        outs, self.outs = self.outs, None
        self.draw(merged(outs))
        now = time.monotonic()
        if now - self.checked_at >= CHECK_S or self.subscriptions.changed.is_set():
            self.subscriptions.changed.clear()
            self.checked_at = now
            self.follow()
        return len(batch)

    def resend(self) -> None:
        """What a new subscriber gets again: the map, the run's first line."""
        topics = self.subscriptions.take()
        if TOPIC_MAP in topics:
            self.draw([self.scene.map(time.time_ns())])
        if TOPIC_EVENTS in topics:
            self.draw(self.first_line)

    def start(self, meta: dict[str, str]) -> None:
        outs = self.scene.start(time.time_ns(), meta)
        self.first_line = [o for o in outs if o.topic == TOPIC_EVENTS]
        self.draw(outs)

    def finished(self) -> bool:
        """The run's result was drawn a moment ago (time for the leaves that follow it)."""
        return self.done_at is not None and time.monotonic() - self.done_at > DRAIN_AFTER_DONE_S

    def run_loop(self) -> int:
        """Until SIGTERM, or the run ended: then the last messages reach the clients before the
        server closes."""
        while not self.stop.is_set() and not self.finished():
            self.resend()
            if self.pump() == 0:
                time.sleep(IDLE_S)
        self.pump()
        self.draw_leaves(float("inf"))
        time.sleep(FLUSH_S)
        for h in [*self.handles, *self.followed.values()]:
            try:
                h.undeclare()
            except Exception:
                pass
        log.info("viewer: drew %d messages of run %s (%d dropped as invalid)", self.messages, self.run,
                 self.drops.total)
        return 0


def main(connect: list[str], run: str, host: str, port: int, meta_json: str, map_spec: str,
         creds: Credentials | None = None, fps: float = FPS) -> int:
    """Serve first (a port in use is the user's to fix: EXIT_CANNOT_SERVE), then join and draw
    at most ``fps`` steps a second until the run ends or SIGTERM."""
    meta = json.loads(meta_json) if meta_json else {}
    grid = load_map(map_spec)
    scene = Scene(grid.obstacles, config_from_dict(json.loads(meta.get("params", "{}"))).bin,
                  min_frame_ns=int(1e9 / fps))
    context = foxglove.Context()
    subscriptions = Subscriptions()
    try:
        server = foxglove.start_server(name=f"binswarm {run}", host=host, port=port, context=context,
                                       server_listener=subscriptions)
    except RuntimeError as e:  # the SDK's error for a port it cannot bind
        log.error("the live view cannot listen on %s:%d: %s", host, port, e)
        return EXIT_CANNOT_SERVE
    try:
        session = open_session("client", connect=connect, creds=creds)
    except ConnectError as e:
        log.error("%s", e)
        server.stop()
        return 1
    channels = SceneChannels(context)
    channels.open(TOPICS)
    scene.wants = channels.wanted
    robots = int(meta["robots"]) if meta.get("robots", "").isdigit() else None
    steps = int(meta["steps"]) if meta.get("steps", "").isdigit() else None
    viewer = Viewer(session, run, scene, channels, subscriptions, P.Limits(grid.obstacles.shape, robots, steps),
                    bytes.fromhex(meta["nonce"]) if meta.get("nonce") else None)
    signal.signal(signal.SIGTERM, lambda *_: viewer.stop.set())
    signal.signal(signal.SIGINT, lambda *_: viewer.stop.set())
    try:
        viewer.listen()
        viewer.start({**meta, "run": run})
        return viewer.run_loop()
    finally:
        server.stop()  # before the channels go: a client must not be told of them going mid-subscription
        channels.close()
        try:
            session.close()
        except Exception:
            pass
