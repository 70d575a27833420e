"""`swarm replay RUN.mcap --foxglove [HOST:]PORT`: a recording served to Foxglove with playback controls.

The recording is first drawn into a Foxglove MCAP (tools.export: the scene the live view
draws), in a temporary directory, so memory stays bounded however long the run. That file is
then served by a foxglove-sdk WebSocket server advertising ``PlaybackControl`` and ``Time``: the
app shows a timeline over the run's time range with play, pause, seek and speed, and this
player answers each request (the structure of the SDK's ws-playback-control-mcap example). After
a seek, the map -- drawn once at the start -- is sent again, since the panels were cleared; every
other topic carries its full state each step.
"""

from __future__ import annotations

import logging
import math
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import foxglove
from foxglove.websocket import (Capability, PlaybackCommand, PlaybackControlRequest, PlaybackState, PlaybackStatus,
                                ServerListener)
from mcap.reader import make_reader

from swarm.net.scene import TOPIC_MAP
from tools.export import ExportSummary, export_foxglove

log = logging.getLogger(__name__)

SPEED_MIN, SPEED_MAX = 0.01, 100.0
TIME_EVERY_NS = 1_000_000_000 // 30  # how often the current time is broadcast while playing
IDLE_S = 0.01
MAX_SLEEP_S = 0.1  # between messages: short, so that a pause or seek is answered at once


def clamp_speed(speed: float) -> float:
    if math.isnan(speed) or speed < SPEED_MIN:
        return SPEED_MIN
    return min(speed, SPEED_MAX)


class Player:
    """Plays one Foxglove MCAP into a context's channels at a speed, from a time; thread-safe
    through :attr:`lock` (the server's listener and the play loop share it)."""

    def __init__(self, path: Path, context: foxglove.Context) -> None:
        self.path, self.context = path, context
        self.lock = threading.Lock()
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None or summary.statistics is None:
            raise ValueError(f"{path}: no summary")
        self.start, self.end = summary.statistics.message_start_time, summary.statistics.message_end_time
        self.channels: dict[str, foxglove.Channel] = {}
        for c in summary.channels.values():  # advertised from the start: a client subscribes before it plays
            self.channel(summary.schemas.get(c.schema_id), c)
        self.status = PlaybackStatus.Paused
        self.speed = 1.0
        self.now = self.start
        self.map_message = self._first(TOPIC_MAP)  # (schema, channel, data), sent again after each seek
        self._file: Any = None
        self._messages: Iterator[Any] | None = None
        self._pending: Any = None
        self._anchor: tuple[float, int] | None = None  # (wall clock, log time) where playing resumed
        self._told = 0
        self._redraw_map = False
        self._open(self.start)

    def _first(self, topic: str) -> tuple[Any, Any, bytes] | None:
        with open(self.path, "rb") as f:
            for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
                return schema, channel, message.data
        return None

    def _open(self, t: int) -> None:
        if self._file is not None:
            self._file.close()
        self._file = open(self.path, "rb")
        self._messages = make_reader(self._file).iter_messages(starting_at=t, log_time_order=True)
        self._pending, self._anchor, self.now = None, None, t

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        for ch in self.channels.values():
            ch.close()

    def channel(self, schema: Any, channel: Any) -> foxglove.Channel:
        ch = self.channels.get(channel.topic)
        if ch is None:
            sdk_schema = None if schema is None else foxglove.Schema(name=schema.name, encoding=schema.encoding,
                                                                      data=schema.data)
            ch = foxglove.Channel(channel.topic, message_encoding=channel.message_encoding, schema=sdk_schema,
                                  context=self.context)
            self.channels[channel.topic] = ch
        return ch

    # -- the controls ----------------------------------------------------------------------
    def play(self) -> None:
        if self.status != PlaybackStatus.Ended:
            self.status, self._anchor = PlaybackStatus.Playing, None

    def pause(self) -> None:
        if self.status != PlaybackStatus.Ended:
            self.status = PlaybackStatus.Paused

    def seek(self, t: int) -> None:
        """Go to ``t`` (clamped to the run) and draw the map again there."""
        t = max(self.start, min(int(t), self.end))
        self._open(t)
        if self.status == PlaybackStatus.Ended:
            self.status = PlaybackStatus.Paused
        self._redraw_map = self.map_message is not None  # after the answer: the server clears on a seek

    def set_speed(self, speed: float) -> None:
        self.speed, self._anchor = clamp_speed(speed), None

    def state(self, request_id: str | None = None, did_seek: bool = False) -> PlaybackState:
        return PlaybackState(current_time=self.now, playback_speed=self.speed, status=self.status,
                             did_seek=did_seek, request_id=request_id)

    # -- playing ---------------------------------------------------------------------------
    def advance(self, server: Any) -> float:
        """Log every message that is due; seconds until the next one (or to idle)."""
        if self._redraw_map and self.map_message is not None:
            schema, channel, data = self.map_message
            self.channel(schema, channel).log(data, log_time=self.now)
            self._redraw_map = False
        if self.status != PlaybackStatus.Playing:
            return IDLE_S
        while True:
            if self._pending is None:
                self._pending = next(self._messages, None)
                if self._pending is None:
                    self.status, self.now = PlaybackStatus.Ended, self.end
                    server.broadcast_playback_state(self.state())
                    return IDLE_S
            schema, channel, message = self._pending
            if self._anchor is None:
                self._anchor = (time.monotonic(), message.log_time)
            wall, logged = self._anchor
            due = wall + (message.log_time - logged) / 1e9 / self.speed
            wait = due - time.monotonic()
            if wait > 0:
                return min(wait, MAX_SLEEP_S)
            self.channel(schema, channel).log(message.data, log_time=message.log_time)
            self.now, self._pending = message.log_time, None
            if self.now - self._told >= TIME_EVERY_NS:
                server.broadcast_time(self.now)
                self._told = self.now


class Controls(ServerListener):
    """Answers the app's playback requests (play, pause, seek, speed) on the player."""

    def __init__(self, player: Player) -> None:
        self.player = player

    def on_playback_control_request(self, request: PlaybackControlRequest) -> PlaybackState:
        p = self.player
        with p.lock:
            did_seek = request.seek_time is not None
            if did_seek:
                p.seek(request.seek_time)
            p.set_speed(request.playback_speed)
            if request.playback_command == PlaybackCommand.Play:
                p.play()
            elif request.playback_command == PlaybackCommand.Pause:
                p.pause()
            return p.state(request.request_id, did_seek)


def prepare(src: str | Path, workdir: Path) -> tuple[Path, ExportSummary]:
    """The recording drawn into a Foxglove MCAP in ``workdir`` (RecordingError, OSError)."""
    out = workdir / "view.mcap"
    return out, export_foxglove(src, out)


def serve(src: str | Path, host: str, port: int, autoplay: bool = False,
          stop: threading.Event | None = None, on_ready: Any = None) -> int:
    """Serve ``src`` until ``stop`` is set (Ctrl-C in the command); the server's port. Raises
    RecordingError for an unusable recording and RuntimeError for a port it cannot listen on."""
    stop = stop or threading.Event()
    with tempfile.TemporaryDirectory(prefix="binswarm-replay-") as tmp:
        view, summary = prepare(src, Path(tmp))
        context = foxglove.Context()
        player = Player(view, context)
        try:
            server = foxglove.start_server(name=f"binswarm replay {summary.run}", host=host, port=port,
                                           context=context, capabilities=[Capability.PlaybackControl, Capability.Time],
                                           playback_time_range=(player.start, player.end),
                                           server_listener=Controls(player))
        except RuntimeError:
            player.close()
            raise
        try:
            if autoplay:
                player.play()
            if on_ready is not None:
                on_ready(server.port, summary)
            while not stop.is_set():
                with player.lock:
                    wait = player.advance(server)
                stop.wait(wait)
        finally:
            server.stop()
            player.close()
        return server.port
