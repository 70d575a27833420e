"""A process that imports a robot's code once and forks the supervisor's robots from it.

Started as `python -m swarm.cli robot`, a robot spends about a quarter of a second of CPU on
importing numpy, zenoh and msgspec before it does anything: at 128 robots on two cores, that was
most of the swarm's start-up (README, Speed). Forked from this server, a robot starts with those
modules loaded and their pages shared until written.

The server runs no thread and never opens a Zenoh session (a process that has one cannot fork,
see ../shared/notes/zenoh.md), and it imports only what a robot imports (tests/swarm/net/test_lean.py).
Each robot is forked twice, so that it becomes the supervisor's own child: the supervisor is a
child subreaper (``PR_SET_CHILD_SUBREAPER``), so it waits for the robot, reads its CPU time from
its zombie and signals it by PID while it is ours, as it does every process it starts with
subprocess. multiprocessing's forkserver keeps its children to itself, which is why it is not
used. The robot's command line reads as the one it would have been started with (setproctitle).

Wire: a Unix socket pair. The supervisor sends ``{"argv": [...]}`` (what follows
``python -m swarm.cli``) with the robot's stderr as an attached descriptor; it gets ``{"pid": N}``
from the first fork, then ``{"reaped": M}`` once the robot is the supervisor's child.
"""

from __future__ import annotations

import ctypes
import gc
import importlib
import json
import logging
import os
import socket
import subprocess
import sys
from collections.abc import Sequence

log = logging.getLogger(__name__)

FORK_ENV = "BINSWARM_FORK"  # 0: the supervisor starts every robot as a new process
#: The command line every child of a launch runs (by name: this layer cannot import it), and what
#: a robot process imports besides it.
CLI = "swarm.cli"
PRELOAD = (CLI, "swarm.net.commands.robot")
MAX_MESSAGE = 1 << 16
FORK_TIMEOUT_S = 30.0  # the first request waits for the server's imports (seconds on a loaded box)
PR_SET_CHILD_SUBREAPER = 36


def command_line(argv: Sequence[str]) -> list[str]:
    """``python -m swarm.cli ARGV``: how a child is started anew, and how a forked one is named."""
    return [sys.executable, "-m", CLI, *argv]


class ForkError(RuntimeError):
    """The server cannot fork (it is gone, or did not answer): start the process another way."""


def set_subreaper(on: bool) -> bool:
    """Make this process the reaper of its orphaned descendants (Linux); False where it cannot."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_CHILD_SUBREAPER, int(on), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


class Forked:
    """A process forked by the server, now a child of ours: the part of subprocess.Popen that
    swarm.net.children uses."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere: its code is lost
                self.returncode = -1
                return self.returncode
            if pid == self.pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode


class ForkServer:
    """The supervisor's end: start the server, fork processes from it, stop it."""

    def __init__(self, env: dict[str, str], stderr: int | None = None, preload: Sequence[str] = ()) -> None:
        """Start the server with ``env`` (what its forks run with) and ``stderr`` (its own log); it
        imports ``preload`` (e.g. the run's planner: binswarm's brings numba) besides :data:`PRELOAD`."""
        self._sock, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._sock.settimeout(FORK_TIMEOUT_S)
        try:
            self.proc = subprocess.Popen([sys.executable, "-m", "swarm.net.forkserver", str(theirs.fileno()),
                                          *preload],
                                         stdin=subprocess.DEVNULL, stderr=stderr, pass_fds=(theirs.fileno(),),
                                         start_new_session=True, env=env)
        finally:
            theirs.close()
        self.subreaper = set_subreaper(True)
        self.broken = not self.subreaper
        if self.broken:
            log.warning("cannot reap orphans here (prctl): robots start as new processes")

    def spawn(self, argv: Sequence[str], stderr: int | None) -> Forked:
        """Fork a process that runs ``swarm.cli.main(argv)`` with ``stderr`` as its fd 2; ForkError
        if the server cannot (the caller then starts the process with subprocess)."""
        if self.broken:
            raise ForkError("the fork server is not available")
        request = json.dumps({"argv": list(argv)}).encode()
        try:
            socket.send_fds(self._sock, [request], [] if stderr is None else [stderr])
            pid = self._receive()["pid"]
            self._receive()  # the first fork reaped: the process is ours now
        except (OSError, KeyError, TypeError, ValueError) as e:  # timeout, EOF, a garbled answer
            self.broken = True
            raise ForkError(f"the fork server failed: {e}") from None
        return Forked(int(pid))

    def _receive(self) -> dict:
        data = self._sock.recv(MAX_MESSAGE)
        if not data:
            raise EOFError("the fork server is gone")
        return json.loads(data)

    def close(self, timeout: float = 0.3) -> None:
        """Stop the server (it exits when its socket closes: at once, unless it is still importing)
        and stop being a subreaper; bounded, within the supervisor's 2 s after a SIGTERM."""
        self._sock.close()
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout)
        if self.subreaper:
            set_subreaper(False)


# -- the server ----------------------------------------------------------------------------------
def serve(sock: socket.socket) -> tuple[dict, list[int]] | None:
    """Answer requests until the supervisor closes the socket (None); in a forked process, return
    its request and descriptors, to become that process."""
    while True:
        try:
            data, fds, _, _ = socket.recv_fds(sock, MAX_MESSAGE, 4)
        except OSError:
            return None
        if not data:
            return None
        try:
            request = json.loads(data)
            if not all(isinstance(a, str) for a in request["argv"]):
                raise ValueError("argv must be strings")
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            log.error("fork server: a malformed request dropped: %s", e)
            for fd in fds:
                os.close(fd)
            return None  # only the supervisor talks to us: a garbled request means it is broken
        sys.stderr.flush()
        first = os.fork()
        if first == 0:
            os.setsid()  # as subprocess's start_new_session: a terminal's Ctrl-C goes to the supervisor only
            second = os.fork()
            if second == 0:
                return request, fds
            sock.send(json.dumps({"pid": second}).encode())
            os._exit(0)
        for fd in fds:
            os.close(fd)
        os.waitpid(first, 0)
        sock.send(json.dumps({"reaped": first}).encode())


def become(request: dict, fds: list[int]) -> int:
    """In the forked process: take the request's stderr, name the process as the command it runs
    would be named, and run it."""
    if fds:
        os.dup2(fds[0], 2)
        for fd in fds:
            os.close(fd)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.close(null)
    try:
        import setproctitle

        setproctitle.setproctitle(" ".join(command_line(request["argv"])))
    except ImportError:  # a name is a convenience: the process runs the same without it
        pass
    return int(importlib.import_module(CLI).main(request["argv"]) or 0)


def main(argv: list[str]) -> int:
    sock = socket.socket(fileno=int(argv[0]))
    for name in (*PRELOAD, *argv[1:]):
        importlib.import_module(name)
    gc.collect()
    gc.freeze()  # what the modules made stays out of the forks' collections: fewer pages copied, less to scan
    got = serve(sock)
    if got is None:
        return 0
    sock.close()
    return become(*got)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
