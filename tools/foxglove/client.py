"""A client of the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1``), on ``websockets``.

It does what the Foxglove app does on connecting: read serverInfo, take the advertised
channels, subscribe to those it wants, and receive the binary message-data frames (opcode 1:
subscription id u32, log time u64, payload). `swarm bench --swarm --foxglove` subscribes one to
everything to measure what a watched run costs; the tests decode what it receives.
"""

from __future__ import annotations

import asyncio
import json
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import websockets

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk servers accept (its websocket/handshake.rs)
MESSAGE_DATA = 0x01  # server binary opcodes
TIME = 0x02
PLAYBACK_STATE = 0x05
PLAYBACK_CONTROL_REQUEST = 0x03  # client binary opcode
PLAY, PAUSE = 0, 1  # playback commands
PLAYING, PAUSED, BUFFERING, ENDED = 0, 1, 2, 3  # playback status


@dataclass
class Channel:
    """An advertised channel: id, topic, encoding and schema as the server described them."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str | None = None

    @classmethod
    def of(cls, c: dict[str, Any]) -> "Channel":
        return cls(int(c["id"]), c["topic"], c["encoding"], c["schemaName"], c.get("schema", ""),
                   c.get("schemaEncoding"))


@dataclass
class Received:
    """What a client saw: the server's info, every channel advertised, every message received
    (topic -> [(log time, payload)]) and the playback states and times broadcast."""

    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    status: list[dict[str, Any]] = field(default_factory=list)  # status messages
    playback: list[PlaybackState] = field(default_factory=list)
    times: list[int] = field(default_factory=list)
    bytes: int = 0

    def topics(self) -> dict[str, Channel]:
        return {c.topic: c for c in self.channels.values()}


@dataclass
class PlaybackState:
    status: int
    current_time: int
    speed: float
    did_seek: bool
    request_id: str


def playback_request(command: int, speed: float, seek: int | None, request_id: str) -> bytes:
    """A PlaybackControlRequest frame (the layout of foxglove-sdk's protocol/common/client)."""
    rid = request_id.encode()
    return struct.pack("<BBfBQI", PLAYBACK_CONTROL_REQUEST, command, speed, seek is not None, seek or 0,
                       len(rid)) + rid


def parse_playback_state(frame: bytes) -> PlaybackState:
    status, now, speed, seek, n = struct.unpack_from("<BQfBI", frame, 1)
    return PlaybackState(status, now, speed, bool(seek), bytes(frame[19:19 + n]).decode())


def parse_frame(frame: bytes) -> tuple[int, int, bytes] | None:
    """(subscription id, log time, payload) of a message-data frame; None for another opcode."""
    if len(frame) < 13 or frame[0] != MESSAGE_DATA:
        return None
    sub, t = struct.unpack_from("<IQ", frame, 1)
    return sub, t, bytes(frame[13:])


class Client:
    """One connection: :meth:`run` until ``until(received)`` holds or ``timeout`` passes."""

    def __init__(self, url: str, topics: Callable[[str], bool] = lambda _: True) -> None:
        self.url, self.wanted = url, topics
        self.got = Received()
        self._subs: dict[int, str] = {}  # subscription id -> topic
        self._next = 1
        self._requests = 0
        self.ws: Any = None

    async def subscribe(self, channels: list[Channel]) -> None:
        subs = []
        for c in channels:
            if self.wanted(c.topic):
                self._subs[self._next] = c.topic
                subs.append({"id": self._next, "channelId": c.id})
                self._next += 1
        if subs:
            await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def send(self, msg: dict[str, Any]) -> None:
        await self.ws.send(json.dumps(msg))

    async def control(self, command: int, speed: float = 1.0, seek: int | None = None, request_id: str = "") -> None:
        """Ask a playback server to play or pause, at ``speed``, after seeking to ``seek`` (ns)."""
        self._requests += 1
        await self.ws.send(playback_request(command, speed, seek, request_id or f"r{self._requests}"))

    async def on_text(self, text: str) -> None:
        msg = json.loads(text)
        op = msg.get("op")
        if op == "serverInfo":
            self.got.server_info = msg
        elif op == "advertise":
            new = [Channel.of(c) for c in msg["channels"]]
            self.got.channels.update({c.id: c for c in new})
            await self.subscribe(new)
        elif op == "unadvertise":
            for cid in msg.get("channelIds", []):
                self.got.channels.pop(int(cid), None)
        elif op == "status":
            self.got.status.append(msg)

    def on_binary(self, frame: bytes) -> None:
        self.got.bytes += len(frame)
        if frame[:1] == bytes([TIME]) and len(frame) >= 9:
            self.got.times.append(struct.unpack_from("<Q", frame, 1)[0])
            return
        if frame[:1] == bytes([PLAYBACK_STATE]):
            self.got.playback.append(parse_playback_state(frame))
            return
        parsed = parse_frame(frame)
        if parsed is not None and parsed[0] in self._subs:
            self.got.messages.setdefault(self._subs[parsed[0]], []).append(parsed[1:])

    async def run(self, timeout: float, until: Callable[[Received], bool] = lambda _: False,
                  on_connect: Callable[["Client"], Any] | None = None, linger: float = 0.0) -> Received:
        """Connect (retrying until ``timeout``: the server may still be starting) and receive
        until ``until`` holds, then ``linger`` seconds more (the server sends control messages,
        such as a playback state, ahead of queued data)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                self.ws = await websockets.connect(self.url, subprotocols=[SUBPROTOCOL], max_size=None,
                                                   open_timeout=max(0.1, deadline - time.monotonic()))
                break
            except (OSError, asyncio.TimeoutError, websockets.InvalidHandshake):
                if time.monotonic() >= deadline:
                    raise
                await asyncio.sleep(0.1)
        task = None
        try:
            task = asyncio.ensure_future(on_connect(self)) if on_connect is not None else None  # beside the receiving
            while time.monotonic() < deadline:
                if until(self.got):
                    deadline = min(deadline, time.monotonic() + linger)
                    until = lambda _: False  # noqa: E731
                try:
                    frame = await asyncio.wait_for(self.ws.recv(), max(0.01, deadline - time.monotonic()))
                except asyncio.TimeoutError:
                    break
                except websockets.ConnectionClosed:
                    break
                if isinstance(frame, str):
                    await self.on_text(frame)
                else:
                    self.on_binary(frame)
            if task is not None and task.done() and task.exception() is not None:
                raise task.exception()
        finally:
            if task is not None and not task.done():
                task.cancel()
            await self.ws.close()
        return self.got


def receive(url: str, timeout: float, until: Callable[[Received], bool] = lambda _: False,
            topics: Callable[[str], bool] = lambda _: True) -> Received:
    """Connect to ``url``, subscribe to every advertised channel ``topics`` accepts, and
    receive until ``until`` holds, the server closes, or ``timeout`` passes."""
    return asyncio.run(Client(url, topics).run(timeout, until))


def main(argv: list[str] | None = None) -> int:
    """``python -m tools.foxglove.client URL [--all]``: subscribe as the app with the layout does
    (or to everything), until the server closes; one JSON line of what came."""
    import argparse

    from tools.foxglove import layout

    p = argparse.ArgumentParser(prog="python -m tools.foxglove.client", description=main.__doc__)
    p.add_argument("url")
    p.add_argument("--all", action="store_true", help="every advertised channel (default: the layout's topics)")
    p.add_argument("--timeout", type=float, default=3600.0, metavar="S")
    args = p.parse_args(argv)
    wanted = layout.topics()
    got = receive(args.url, args.timeout, topics=(lambda _: True) if args.all else (lambda t: t in wanted))
    print(json.dumps({"bytes": got.bytes, "messages": {t: len(v) for t, v in sorted(got.messages.items())}}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
