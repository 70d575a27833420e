"""Shared helpers for tests that start real processes: bounded in time, and they clean up."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def processes_with(needle: str) -> list[int]:
    """PIDs whose command line contains ``needle`` (a test's unique run id)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if needle in cmd:
            found.append(int(entry.name))
    return found


def swarm_roles(needle: str) -> dict[int, str]:
    """PID -> command (robot, world, record, ...) of the `python -m swarm.cli COMMAND` processes
    whose command line contains ``needle``."""
    roles = {}
    for pid in processes_with(needle):
        try:
            # a forked robot's command line is one string (swarm.net.forkserver names it with setproctitle)
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").replace("\0", " ").split()
        except OSError:
            continue
        if "swarm.cli" in argv:
            rest = argv[argv.index("swarm.cli") + 1:]
            roles[pid] = next((a for a in rest if not a.startswith("-")), "?")
    return roles


def wait_gone(needle: str, timeout: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        left = processes_with(needle)
        if not left:
            return []
        time.sleep(0.05)
    return processes_with(needle)


class Swarm:
    """Starts `swarm` subcommands with a unique run id; kills whatever is left at teardown."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.run_id = "t-" + uuid.uuid4().hex[:12]
        self.procs: list[subprocess.Popen] = []

    def start(self, *argv: str, **kw) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "swarm.cli", *argv]
        p = subprocess.Popen(cmd, cwd=kw.pop("cwd", self.tmp), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)
        self.procs.append(p)
        return p

    def launch(self, *argv: str, timeout: float = 60.0) -> tuple[int, str, str, dict | None]:
        out = self.tmp / f"{self.run_id}-{len(self.procs)}.json"
        p = self.start("launch", "--run", self.run_id, "--quiet", "--json", str(out), *argv)
        try:
            stdout, stderr = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            stdout, stderr = p.communicate()
            pytest.fail(f"swarm launch timed out after {timeout} s\n{stderr[-3000:]}")
        doc = json.loads(out.read_text()) if out.exists() else None
        return p.returncode, stdout, stderr, doc

    def sim(self, *argv: str) -> dict:
        out = self.tmp / f"sim-{len(self.procs)}.json"
        from swarm.cli import main

        assert main(["sim", "--no-files", "--json", str(out), *argv]) == 0
        return json.loads(out.read_text())

    def cleanup(self) -> list[int]:
        for p in self.procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)
        left = wait_gone(self.run_id, 5.0)
        for pid in left:  # only ours: their command line carries this test's run id
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        return left


@pytest.fixture
def swarm_runner(tmp_path):
    s = Swarm(tmp_path)
    yield s
    left = s.cleanup()
    assert not left, f"processes left behind: {left}"


def resigned(recording: Path, env: dict) -> bytes:
    """``env`` (a raw envelope, changed) signed again with the key of the sender it names, from the
    credentials the run kept beside its recording (``creds/``): an authentic but wrong message."""
    from swarm.net import protocol as P
    from swarm.net.credentials import Credentials

    env = {k: v for k, v in env.items() if k not in ("sig", "mac")}
    return P.pack_envelope(env, Credentials.of(recording.parent / "creds", env["sender"]).signer())


@pytest.fixture(scope="session")
def recorded_run(tmp_path_factory):
    """One real recorded swarm run, shared by the recording tests: (mcap path, run result dict).

    Scenario: random:20x20:seed=3, 4 robots, 30 steps, seed 5, proposed. The run's credentials
    are kept beside it (``creds/``), so that tests can forge authentic messages (:func:`resigned`).
    """
    tmp = tmp_path_factory.mktemp("recorded")
    s = Swarm(tmp)
    try:
        mcap = tmp / "run.mcap"
        code, _, err, doc = s.launch("--map", "random:20x20:seed=3", "--robots", "4", "--steps", "30", "--seed", "5",
                                     "--record", str(mcap), "--keep-credentials", str(tmp / "creds"))
        assert code == 0, err[-2000:]
        yield mcap, doc
    finally:
        s.cleanup()


class CpuBurners:
    """``n`` busy-looping processes, to overload the machine on purpose; started here and ended
    here, by PID (``with CpuBurners(2): ...``)."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> "CpuBurners":
        for _ in range(self.n):
            self.procs.append(subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL,
                                               start_new_session=True))
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=5)


def signal_all(pids, sig: int) -> None:
    """Send ``sig`` to each PID (ours: found by this test's run id), ignoring those already gone."""
    for pid in pids:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def wait_for_roles(needle: str, count: int, timeout: float) -> dict[int, str]:
    """Until ``count`` `swarm` processes carry ``needle`` (or the timeout): PID -> role."""
    deadline = time.monotonic() + timeout
    roles = swarm_roles(needle)
    while len(roles) < count and time.monotonic() < deadline:
        time.sleep(0.1)
        roles = swarm_roles(needle)
    return roles
