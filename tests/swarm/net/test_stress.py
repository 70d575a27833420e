"""A swarm run always ends: on an overloaded machine it finishes or fails with one line, a stalled
run fails, and SIGTERM or Ctrl-C ends the supervisor within 2 s whatever its children are doing,
leaving none of them behind."""

import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from swarm.net import children as C
from swarm.net import supervisor as S
from swarm.net.supervisor import Supervisor
from tests.conftest import CpuBurners, signal_all, wait_for_roles, wait_gone
from world.scenario import build_scenario

FAILED = re.compile(r"^swarm launch: failed: .+$")


def outcome_is_one_line(code: int, err: str, doc: dict | None) -> None:
    """Finished (exit 0, a result), or failed with one `swarm launch: failed: ...` line, the last
    the supervisor wrote (the children share its stderr, and their warnings come before)."""
    lines = err.strip().splitlines()
    if code == 0:
        assert doc is not None
    else:
        assert code == 1 and lines and FAILED.match(lines[-1]), err[-2000:]
        assert sum(1 for line in lines if line.startswith("swarm launch:")) == 1, err[-2000:]


def stepping(run_id: str, timeout: float) -> bool:
    """Until the world of ``run_id`` has saved its snapshot after a step (so step events flow; a
    loaded machine may take a while to start the swarm)."""
    deadline = time.monotonic() + timeout
    seen: set[int] = set()
    while time.monotonic() < deadline:
        for snap in Path(tempfile.gettempdir()).glob(f"binswarm-{run_id}-*/world.snapshot"):
            try:
                seen.add(snap.stat().st_mtime_ns)
            except OSError:
                pass
        if len(seen) >= 3:
            return True
        time.sleep(0.05)
    return False


def test_many_robots_on_an_overloaded_machine_end(swarm_runner):
    """44 robots on 40x40 with a short deadline while two CPU burners (one per core) compete: the
    run ends within a bound, finished or failed in one line, and no process is left."""
    robots, steps, deadline, join = 44, 4, 0.5, 60.0
    scenario = build_scenario("random:40x40:seed=1", robots=robots, steps=steps, seed=0)
    stall = Supervisor(scenario, "proposed", deadline_s=deadline).stall_limit_s
    bound = join + stall + steps * deadline + 30  # start-up, a stall, the steps, shutdown and slack
    t0 = time.monotonic()
    with CpuBurners(2):
        code, _, err, doc = swarm_runner.launch("--map", "random:40x40:seed=1", "--robots", str(robots),
                                                "--steps", str(steps), "--deadline", str(deadline),
                                                "--join-timeout", str(join),
                                                "--record", str(swarm_runner.tmp / "stress.mcap"), timeout=bound + 30)
    elapsed = time.monotonic() - t0
    print(f"{robots} robots: exit {code} after {elapsed:.1f} s: {err.strip().splitlines()[-1:] if code else 'done'}")
    assert elapsed < bound, f"{elapsed:.0f} s > {bound:.0f} s"
    outcome_is_one_line(code, err, doc)
    assert not wait_gone(swarm_runner.run_id, 3.0)


def test_a_stalled_run_fails_in_one_line(swarm_runner):
    """The world frozen mid-run (SIGSTOP, never continued): no step progress for the stall limit
    fails the run with its reason, and every process is ended."""
    deadline, robots = 0.3, 3
    scenario = build_scenario("random:20x20:seed=1", robots=robots, steps=5, seed=0)
    stall = Supervisor(scenario, "proposed", deadline_s=deadline).stall_limit_s
    out = swarm_runner.tmp / "stalled.json"
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-record", "--json", str(out),
                             "--map", "random:20x20:seed=1", "--robots", str(robots), "--steps", "100000",
                             "--deadline", str(deadline))
    roles = wait_for_roles(swarm_runner.run_id, robots + 2, 30)
    world = [pid for pid, role in roles.items() if role == "world"]
    assert world and stepping(swarm_runner.run_id, 60) and sup.poll() is None
    signal_all(world, signal.SIGSTOP)
    t0 = time.monotonic()
    _, err = sup.communicate(timeout=stall + 30)
    elapsed = time.monotonic() - t0
    lines = err.strip().splitlines()
    assert sup.returncode == 1 and re.match(r"swarm launch: failed: no progress since step \d+ for \d+ s", lines[-1]), \
        err[-2000:]
    assert stall - 0.5 < elapsed < stall + 10
    assert not wait_gone(swarm_runner.run_id, 3.0)
    assert not out.exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_ends_a_swarm_of_stopped_processes_within_2_s(swarm_runner, sig):
    """Every child SIGSTOPped (they can act on nothing), then SIGTERM or SIGINT to the supervisor:
    it is gone within 2 s and none of its processes survives."""
    robots = 6
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files",
                             "--record", str(swarm_runner.tmp / "stopped.mcap"),
                             "--map", "random:40x40:seed=1", "--robots", str(robots), "--steps", "100000")
    roles = wait_for_roles(swarm_runner.run_id, robots + 3, 30)  # + world, recorder, the supervisor
    time.sleep(1.0)  # stepping now
    assert sup.poll() is None
    children = [pid for pid in roles if pid != sup.pid]
    assert len(children) == robots + 2
    signal_all(children, signal.SIGSTOP)
    time.sleep(0.3)
    t0 = time.monotonic()
    sup.send_signal(sig)
    sup.wait(timeout=10)
    elapsed = time.monotonic() - t0
    left = wait_gone(swarm_runner.run_id, 1.0)
    assert elapsed < 2.0, f"the supervisor took {elapsed:.2f} s"
    assert not left, f"left behind: {left}"
    assert sup.returncode == 130
    assert "stopped" in sup.stderr.read()


def test_closing_the_router_is_bounded():
    """zenoh's close can block while a peer does not read: the supervisor waits CLOSE_WAIT_S."""
    release = threading.Event()

    class StuckBus:
        def close(self) -> None:
            release.wait(5)

    sup = Supervisor(build_scenario("random:12x12:seed=1", robots=2, steps=3, seed=0), "proposed")
    t0 = time.monotonic()
    try:
        sup.close_bus(StuckBus())
        assert time.monotonic() - t0 < S.CLOSE_WAIT_S + 0.5
        assert sup in S._STUCK
    finally:
        release.set()
        sup._closer.join(2)
        S._STUCK.remove(sup)


def test_the_stall_limit_grows_with_the_deadline_and_the_swarm():
    small = Supervisor(build_scenario("random:40x40:seed=1", robots=4, steps=3, seed=0), "proposed")
    big = Supervisor(build_scenario("random:40x40:seed=1", robots=64, steps=3, seed=0), "proposed")
    slow = Supervisor(build_scenario("random:40x40:seed=1", robots=4, steps=3, seed=0), "proposed", deadline_s=3.0)
    assert small.stall_limit_s < big.stall_limit_s and small.stall_limit_s < slow.stall_limit_s
    assert small.stall_limit_s >= S.STALL_DEADLINES * small.deadline_s
    assert Supervisor(small.scenario, "proposed", stall_s=7.0).stall_limit_s == 7.0



def _child(role: str, code: str) -> C.Child:
    """A child like the supervisor's (own session); it prints a line when ``code`` has set up."""
    return C.Child(role, subprocess.Popen([sys.executable, "-c", code.replace("READY", "print('ready', flush=True)")],
                                          stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, text=True,
                                          start_new_session=True))


def test_stopping_children_that_are_stopped_or_ignore_sigterm_is_bounded():
    """One child SIGSTOPped, one ignoring SIGTERM, one well-behaved: all gone within the grace
    period plus the reaping of what had to be killed."""
    sup = Supervisor(build_scenario("random:12x12:seed=1", robots=2, steps=3, seed=0), "proposed")
    ignore = "import signal, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\nREADY\ntime.sleep(60)"
    sup.children = [_child("robot0", "import time\nREADY\ntime.sleep(60)"), _child("robot1", ignore),
                    _child("world", "import time\nREADY\ntime.sleep(60)")]
    try:
        for c in sup.children:  # up, and robot1 ignores SIGTERM by now
            assert c.proc.stdout.readline().strip() == "ready"
        sup.children[0].signal(signal.SIGSTOP)
        t0 = time.monotonic()
        sup.stop_children(S.SIGNAL_GRACE_S)
        elapsed = time.monotonic() - t0
        assert all(c.proc.returncode is not None for c in sup.children)
        assert elapsed < S.SIGNAL_GRACE_S + C.KILL_WAIT_S + 0.2
        assert sup.children[1].proc.returncode == -signal.SIGKILL  # it ignored SIGTERM
    finally:
        for c in sup.children:
            if c.proc.poll() is None:
                c.proc.kill()
                c.proc.wait(5)


def test_a_childs_cpu_time_is_read_before_it_is_reaped():
    """CPU time from /proc of the zombie (after it exited, before the reaping), peak RSS while it runs."""
    c = _child("robot0", "import time\nREADY\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass\n"
                         "time.sleep(0.3)")
    try:
        assert c.proc.stdout.readline().strip() == "ready"
        c.sample()
        assert c.hwm_kb > 1000 and c.poll() is None
        deadline = time.monotonic() + 10
        while c.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        assert c.proc.returncode == 0
        assert 0.25 <= c.cpu_s < 5
    finally:
        if c.proc.poll() is None:
            c.proc.kill()
            c.proc.wait(5)


def test_a_child_never_blocks_on_a_stderr_nobody_reads():
    """The relay reads the children's stderr at once; when our own stderr takes nothing it keeps
    the latest part, drops the rest, and its flush is bounded."""
    r, w = os.pipe()  # our "stderr": never read
    relay = C.StderrRelay(out_fd=w)
    err = relay.pipe()
    flood = "import sys\nfor _ in range(3000): sys.stderr.write('x' * 999 + '\\n')"
    p = subprocess.Popen([sys.executable, "-c", flood],
                         stdin=subprocess.DEVNULL, stderr=err, start_new_session=True)
    os.close(err)
    try:
        assert p.wait(timeout=30) == 0  # 3 MB written: far beyond any pipe's capacity
        t0 = time.monotonic()
        assert relay.close(0.3) is False  # nobody takes it
        assert time.monotonic() - t0 < 1.0
        assert relay.dropped > 0 and relay.size <= C.RELAY_MAX_BYTES
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)
        os.close(r)  # the writer's blocked write fails now, and it ends
        relay.writer.join(2)
        os.close(w)
    assert not relay.writer.is_alive() and not relay.reader.is_alive()


def test_a_launch_whose_stderr_nobody_reads_still_ends(swarm_runner):
    """`swarm launch` with its stderr a pipe that is only read at the end, a flood of warnings (a
    16-robot chain with a 40 ms deadline goes around robots every step): the run still ends."""
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--no-record",
                             "--map", "random:40x40:seed=1", "--robots", "16", "--steps", "150", "--deadline", "0.04")
    try:
        code = sup.wait(timeout=90)  # nothing reads its stderr meanwhile
    except subprocess.TimeoutExpired:
        pytest.fail("swarm launch with an unread stderr did not end within 90 s")
    assert code == 0
    assert not wait_gone(swarm_runner.run_id, 3.0)
