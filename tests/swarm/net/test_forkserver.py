"""The fork server: robots forked from a process that imported their code, as the supervisor's own
children, named and signalled as if started anew; a server that is gone is an error the
supervisor can fall back from, and a launch forks its robots and gets `sim`'s paths."""

from __future__ import annotations

import ctypes
import os
import signal
import time
from pathlib import Path

import pytest

from swarm.net import forkserver as F
from swarm.net.transport import free_port
from tests.swarm.net.test_lean import HEAVY, VIEW, heavy_in, mapped_packages

PR_GET_CHILD_SUBREAPER = 37


@pytest.fixture
def server():
    s = F.ForkServer(dict(os.environ, OPENBLAS_NUM_THREADS="1"))
    yield s
    s.close()


def parent_of(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def command_line(pid: int) -> list[str]:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode().split()


def wait_code(proc: F.Forked, timeout: float) -> int | None:
    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    return proc.returncode


def subreaper() -> int:
    value = ctypes.c_int(-1)
    ctypes.CDLL(None).prctl(PR_GET_CHILD_SUBREAPER, ctypes.byref(value), 0, 0, 0)
    return value.value


def test_a_forked_command_is_our_child_with_its_own_stderr_and_exit_code(server):
    r, w = os.pipe()
    try:
        proc = server.spawn(["robot", "--connect", "tcp/127.0.0.1:1", "--run", "x", "--id", "-1"], w)
    finally:
        os.close(w)
    assert parent_of(proc.pid) == os.getpid()  # running or a zombie: ours until reaped
    assert wait_code(proc, 30) == 2
    with os.fdopen(r) as err:
        assert err.read().strip() == "swarm robot: error: --id must be >= 0, got -1"


def test_a_forked_robot_is_named_as_its_command_and_stops_on_sigterm(server):
    port = free_port()  # nothing listens there: the robot waits for its router
    argv = ["robot", "--connect", f"tcp/127.0.0.1:{port}", "--run", "t-fork", "--id", "3", "--timeout", "30"]
    proc = server.spawn(argv, None)
    try:
        want = ["-m", "swarm.cli", *argv]
        deadline = time.monotonic() + 10
        while (cmdline := command_line(proc.pid))[1:] != want and time.monotonic() < deadline:
            time.sleep(0.02)  # it names itself once it runs
        assert cmdline[1:] == want
        time.sleep(0.3)
        assert proc.poll() is None
        os.kill(proc.pid, signal.SIGTERM)
        assert wait_code(proc, 5) is not None
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            wait_code(proc, 5)


def test_the_server_holds_a_robots_modules_and_nothing_heavy(server):
    proc = server.spawn(["--version"], None)  # the first answer: the server has imported its modules
    assert wait_code(proc, 30) == 0
    packages = mapped_packages(server.proc.pid)
    assert {"zenoh", "numpy", "nacl"} <= packages, sorted(packages)
    assert not heavy_in(packages) and not packages & {*VIEW, "cryptography"}, sorted(packages)


def test_closing_ends_the_server_and_the_subreaper():
    s = F.ForkServer(dict(os.environ))
    assert subreaper() == 1
    s.close()
    assert s.proc.returncode is not None and subreaper() == 0


def test_a_server_that_is_gone_is_a_fork_error_every_time():
    s = F.ForkServer(dict(os.environ))
    try:
        s.proc.kill()
        s.proc.wait(10)
        for _ in range(2):
            with pytest.raises(F.ForkError):
                s.spawn(["--version"], None)
    finally:
        s.close()


@pytest.mark.parametrize("fork", ["1", "0"])
def test_a_launch_forks_its_robots_and_gets_sims_paths(monkeypatch, fork):
    """In-process, so that the supervisor's children can be looked at: forked robots (the world
    started anew); with BINSWARM_FORK=0 every robot started anew; the same paths as `sim` both ways."""
    import subprocess

    from swarm.net.supervisor import Supervisor
    from swarm.sim import simulate
    from world.scenario import build_scenario

    monkeypatch.setenv(F.FORK_ENV, fork)
    scenario = build_scenario("random:16x16:seed=2", robots=3, steps=8, seed=1)
    sup = Supervisor(scenario, "proposed", secure=False, deadline_s=5.0)
    result = sup.run()
    kinds = {c.role: type(c.proc) for c in sup.children}
    robot = F.Forked if fork == "1" else subprocess.Popen
    assert kinds == {"world": subprocess.Popen, "robot0": robot, "robot1": robot, "robot2": robot}
    assert result.paths == simulate(scenario, "proposed").result.paths
    assert subreaper() == 0


def test_a_supervisor_whose_server_fails_starts_robots_anew(monkeypatch, caplog):
    """A fork error is logged once and the robot is started with subprocess instead (the run
    goes on); the server is not asked again."""
    import subprocess

    from swarm.net.supervisor import Supervisor
    from world.scenario import build_scenario

    class Gone:
        calls = 0

        def spawn(self, argv, stderr):
            Gone.calls += 1
            raise F.ForkError("the fork server failed: gone")

        def close(self):
            pass

    sup = Supervisor(build_scenario("random:12x12:seed=1", robots=2, steps=3, seed=0), "proposed", secure=False)
    sup._forks = Gone()
    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: started.append(cmd) or "popen")
    child = sup.spawn("robot0", ["robot", "--id", "0"])
    assert child.proc == "popen" and started[0][1:] == ["-m", "swarm.cli", "robot", "--id", "0"]
    assert Gone.calls == 1 and "robots start as new processes" in caplog.text
    assert sup.spawn("robot1", ["robot", "--id", "1"]).proc == "popen" and Gone.calls == 1
    assert sup.spawn("world", ["world"]).proc == "popen" and len(started) == 3
