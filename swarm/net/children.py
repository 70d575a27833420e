"""The processes a supervisor starts, as it sees them: each child's CPU time and peak memory
from /proc, bounded waits for their exit, signals by PID only while the PID is still ours, and
the relay that passes their stderr on without ever letting a child block on its log."""

from __future__ import annotations

import collections
import logging
import os
import selectors
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from swarm.net.forkserver import Forked

log = logging.getLogger(__name__)

KILL_WAIT_S = 0.5  # reaping a SIGKILLed child
RELAY_MAX_BYTES = 1 << 20  # the children's stderr waiting for ours; beyond it the oldest is dropped
RELAY_FLUSH_S = 0.3  # at the end, how long the relay may take to pass on what is left
EXIT_CANNOT_SERVE = 3  # the live viewer's exit code when its port cannot be listened on: restarting would not help


_CLK_TCK = os.sysconf("SC_CLK_TCK")


def proc_cpu_s(pid: int) -> float | None:
    """utime + stime of process ``pid`` (all its threads) in seconds, from /proc/PID/stat (a
    zombie still has it); None if it cannot be read."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_bytes().rsplit(b")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _CLK_TCK
    except (OSError, IndexError, ValueError):
        return None


def proc_hwm_kb(pid: int) -> int | None:
    """The peak resident set (VmHWM, kB) of process ``pid``; None once it has exited."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (OSError, IndexError, ValueError):
        pass
    return None


@dataclass
class Child:
    role: str
    proc: subprocess.Popen | Forked  # started anew, or forked (swarm.net.forkserver)
    reported: bool = False  # its exit has been handled
    cpu_s: float = 0.0  # utime + stime, last read (at its exit: the final figure)
    hwm_kb: int = 0  # peak RSS, last read while it ran

    @property
    def pid(self) -> int:
        return self.proc.pid

    def sample(self, rss: bool = True) -> None:
        """Read its CPU time (and peak RSS) now; nothing once reaped (the PID may be reused)."""
        if self.proc.returncode is not None:
            return
        cpu = proc_cpu_s(self.pid)
        if cpu is not None:
            self.cpu_s = max(self.cpu_s, cpu)
        hwm = proc_hwm_kb(self.pid) if rss else None
        if hwm is not None:
            self.hwm_kb = max(self.hwm_kb, hwm)

    def poll(self) -> int | None:
        """Its exit code, or None while it runs. An exited child's CPU time is read from the
        zombie before it is reaped."""
        if self.proc.returncode is None:
            try:
                exited = os.waitid(os.P_PID, self.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
            except ChildProcessError:  # reaped behind our back: Popen sorts it out
                exited = True
            if exited is None:
                return None
            self.sample(rss=False)
        return self.proc.poll()

    def signal(self, sig: int) -> None:
        """By PID, only while not reaped (until then the PID is still ours)."""
        if self.proc.returncode is None:
            send_signal(self.pid, sig)


def wait_exit(children: list[Child], timeout: float) -> list[Child]:
    """Wait (polling, bounded) until the children have exited; those still running."""
    deadline = time.monotonic() + timeout
    live = [c for c in children if c.poll() is None]
    while live and time.monotonic() < deadline:
        time.sleep(0.01)
        live = [c for c in live if c.poll() is None]
    return live


class StderrRelay:
    """The children's stderr, passed on to ours by two threads: one reads every child's pipe as
    soon as anything is there, so that no child ever blocks on its log; one writes to our stderr
    (fd 2), which blocks when whoever reads it does not. Then the relay keeps the latest
    ``RELAY_MAX_BYTES`` and counts what it drops -- the swarm goes on, and the supervisor's own
    log lines go through the relay too (:meth:`stream`), so that it never blocks on them either.
    """

    def __init__(self, out_fd: int = 2) -> None:
        self.out_fd = out_fd
        self.selector = selectors.DefaultSelector()
        self.chunks: collections.deque[bytes] = collections.deque()
        self.size = self.dropped = 0
        self.cv = threading.Condition()
        self.pending: list[int] = []  # read ends to register (by the reader thread)
        self.open = 0  # read ends not at EOF yet
        self.closing = False
        self.writing = False  # the writer is in a write (that may block)
        self.line_open = False  # what was queued last did not end its line (the progress display)
        self.reader = threading.Thread(target=self._read, name="stderr-relay-in", daemon=True)
        self.writer = threading.Thread(target=self._write, name="stderr-relay-out", daemon=True)
        self.reader.start()
        self.writer.start()

    def pipe(self) -> int:
        """A new pipe's write end, for a child's stderr (close it once the child has it)."""
        r, w = os.pipe()
        with self.cv:
            self.pending.append(r)
            self.open += 1
        return w

    def put(self, data: bytes) -> None:
        """Queue ``data`` for our stderr; a line that follows the progress display (a ``\r`` line
        with no newline yet) starts on a line of its own."""
        with self.cv:
            if data.startswith(b"\r"):
                self.line_open = not data.endswith(b"\n")
            else:
                if self.line_open and not data.startswith(b"\n"):
                    data = b"\n" + data
                self.line_open = False
            self.chunks.append(data)
            self.size += len(data)
            while self.size > RELAY_MAX_BYTES and len(self.chunks) > 1:
                old = self.chunks.popleft()
                self.size -= len(old)
                self.dropped += len(old)
            self.cv.notify_all()

    def _read(self) -> None:
        while True:
            with self.cv:
                pending, self.pending = self.pending, []
                if self.closing and not self.open:
                    return
            for fd in pending:
                self.selector.register(fd, selectors.EVENT_READ)
            for key, _ in self.selector.select(timeout=0.05):
                try:
                    data = os.read(key.fd, 1 << 16)
                except OSError:
                    data = b""
                if data:
                    self.put(data)
                else:  # EOF: the child (and anything it handed the pipe to) is gone
                    self.selector.unregister(key.fd)
                    os.close(key.fd)
                    with self.cv:
                        self.open -= 1
                        self.cv.notify_all()

    def _write(self) -> None:
        while True:
            with self.cv:
                while not self.chunks:
                    if self.closing and not self.open:
                        return
                    self.cv.wait(0.05)
                data = self.chunks.popleft()
                self.size -= len(data)
                self.writing = True
            try:
                while data:
                    data = data[os.write(self.out_fd, data):]
            except OSError:
                pass
            with self.cv:
                self.writing = False
                self.cv.notify_all()

    def flush(self, timeout: float) -> bool:
        """Wait (bounded) until what the children wrote so far and what is buffered is out; False
        when our stderr does not take it (nobody reads it)."""
        deadline = time.monotonic() + timeout
        with self.cv:
            while (self.chunks or self.writing or (self.closing and self.open)) and time.monotonic() < deadline:
                self.cv.wait(0.02)
            return not (self.chunks or self.writing)

    def close(self, timeout: float) -> bool:
        """No more children: pass on what they left (until every pipe's EOF), bounded in time."""
        with self.cv:
            self.closing = True
            self.cv.notify_all()
        ok = self.flush(timeout)
        if self.dropped:
            log.warning("%d bytes of the processes' stderr were dropped: nobody read it", self.dropped)
        return ok

    def stream(self) -> "RelayStream":
        return RelayStream(self)


class RelayStream:
    """A text stream into the relay (what the supervisor's log handlers write to meanwhile)."""

    def __init__(self, relay: StderrRelay) -> None:
        self.relay = relay

    def write(self, text: str) -> int:
        self.relay.put(text.encode(errors="replace"))
        return len(text)

    def flush(self) -> None:
        pass


def send_signal(pid: int, sig: int) -> None:
    """``os.kill``, quiet when the process is already gone."""
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass
