"""The real swarm: processes over Zenoh on loopback must reproduce `swarm sim` exactly."""

import signal
import time

import pytest

from swarm.planners import ALGORITHMS, planner_class
from swarm.cli import main
from swarm.net.transport import free_port
from tests.conftest import processes_with, wait_gone

DISTRIBUTED = [a for a in ALGORITHMS if planner_class(a).distributed]


@pytest.mark.parametrize("algorithm,robots,size", [(a, n, s) for a, n, s in zip(
    DISTRIBUTED, [8, 3, 5, 4, 8, 2, 6], ["20x20", "30x20", "20x20", "24x24", "20x20", "20x20", "20x20"])])
def test_launch_reproduces_sim(swarm_runner, algorithm, robots, size):
    args = ["--map", f"random:{size}:seed=4", "--robots", str(robots), "--seed", "3", "--steps", "25",
            "--algorithm", algorithm]
    code, out, err, doc = swarm_runner.launch(*args, "--deadline", "5")  # no going around slow peers on a busy CI
    assert code == 0, err[-2000:]
    assert "coverage" in out
    ref = swarm_runner.sim(*args)
    assert doc["robots"] == ref["robots"]
    assert doc["coverage"] == ref["coverage"] and doc["targets_found"] == ref["targets_found"]
    assert doc == ref


def test_planner_knobs_reach_the_robots(swarm_runner):
    """``--set`` travels to the world and the robots: the swarm runs the changed planner, as sim does."""
    args = ["--map", "random:20x20:seed=3", "--robots", "4", "--seed", "0", "--steps", "30",
            "--algorithm", "frontier"]
    code, _, err, doc = swarm_runner.launch(*args, "--set", "frontier.beta=2.0", "--deadline", "5")
    assert code == 0, err[-2000:]
    assert doc == swarm_runner.sim(*args, "--set", "frontier.beta=2.0")
    assert doc["robots"] != swarm_runner.sim(*args)["robots"]  # the knob changes the paths


def test_default_scenario_launch_equals_sim(swarm_runner):
    code, _, err, doc = swarm_runner.launch("--deadline", "5")
    assert code == 0, err[-2000:]
    assert doc == swarm_runner.sim()


@pytest.mark.parametrize("security", ["secured", "insecure"])
def test_external_robots_join(swarm_runner, security):
    """Robots started by hand join a launch: with certificates of the CA `swarm credentials` made
    (the robots' credentials only reach them as files), or over plain TCP with --insecure."""
    port = free_port()
    args = ["--map", "random:20x20:seed=8", "--robots", "3", "--steps", "15", "--seed", "2"]
    out = swarm_runner.tmp / "ext.json"
    if security == "secured":
        ca = swarm_runner.tmp / "ca"
        assert main(["credentials", "init", str(ca)]) == 0
        for k in range(3):
            assert main(["credentials", "issue", str(ca), "--role", f"robot{k}"]) == 0
        ep, extra = f"tls/127.0.0.1:{port}", ["--credentials", str(ca)]
    else:
        ep, extra = f"tcp/127.0.0.1:{port}", []
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--listen", ep, "--external-robots",
                             "--json", str(out), "--deadline", "5", *args, *extra,
                             *(["--insecure"] if security == "insecure" else []))
    robots = [swarm_runner.start("robot", "--connect", ep, "--run", swarm_runner.run_id, "--id", str(k), *extra)
              for k in range(3)]
    stdout, stderr = sup.communicate(timeout=60)
    assert sup.returncode == 0, stderr[-2000:]
    for r in robots:
        assert r.wait(timeout=10) == 0
    import json

    assert json.loads(out.read_text()) == swarm_runner.sim(*args)


def test_sigterm_stops_everything_quickly(swarm_runner):
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files",
                             "--map", "random:40x40:seed=1", "--robots", "6", "--steps", "100000")
    deadline = time.monotonic() + 30
    while len(processes_with(swarm_runner.run_id)) < 8 and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # running steps now
    assert sup.poll() is None
    t0 = time.monotonic()
    sup.send_signal(signal.SIGTERM)
    sup.wait(timeout=10)
    left = wait_gone(swarm_runner.run_id, 10)
    elapsed = time.monotonic() - t0
    assert not left
    assert sup.returncode != 0
    # The supervisor promises 2 s; allow slack for a loaded CI machine.
    assert elapsed < 6, f"stopping took {elapsed:.1f} s"


def test_launch_bad_input_is_one_line(swarm_runner):
    code, _, err, _ = swarm_runner.launch("--robots", "0")
    assert code == 2 and len(err.strip().splitlines()) == 1
    ca = swarm_runner.tmp / "ca"
    assert main(["credentials", "init", str(ca)]) == 0
    for argv, why in [(["--external-robots"], "--credentials DIR"),
                      (["--external-robots", "--insecure"], "--listen tcp/IP:PORT"),
                      (["--listen", "tcp/127.0.0.1:1"], "a secured run listens on tls/IP:PORT"),
                      (["--listen", "tls/127.0.0.1:1", "--insecure"], "an insecure run listens on tcp/IP:PORT"),
                      (["--insecure", "--credentials", str(ca)], "--insecure runs without credentials"),
                      (["--credentials", str(swarm_runner.tmp / "none")], "no CA certificate"),
                      (["--keep-credentials", str(ca / "ca.pem")], "not a directory")]:
        code, _, err, _ = swarm_runner.launch(*argv)
        assert code == 2 and why in err and len(err.strip().splitlines()) == 1, (argv, err)


def test_credentials_mistakes_are_one_line(tmp_path, capsys):
    ca = tmp_path / "ca"
    assert main(["credentials", "init", str(ca)]) == 0
    for argv, why in [(["credentials", "init", str(ca)], "already holds a CA"),
                      (["credentials", "issue", str(ca), "--role", "pilot"], "role 'pilot'"),
                      (["credentials", "issue", str(tmp_path / "none"), "--role", "robot1"], "no CA certificate"),
                      (["robot", "--connect", "tls/127.0.0.1:1", "--run", "r", "--id", "1"], "need --credentials"),
                      (["robot", "--connect", "tcp/127.0.0.1:1", "--run", "r", "--id", "1", "--credentials", str(ca)],
                       "--credentials is for tls/"),
                      (["robot", "--connect", "tls/127.0.0.1:1", "--run", "r", "--id", "1", "--credentials", str(ca)],
                       "no certificate for robot1")]:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert why in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert main(["credentials", "issue", str(ca), "--role", "robot1", "--out", str(tmp_path / "r1")]) == 0
    assert sorted(p.name for p in (tmp_path / "r1").iterdir()) == ["ca.pem", "robot1.key", "robot1.pem"]


def test_the_default_deadline_is_the_planners():
    """binswarm's re-planning decisions take longer than a step of the others: its default deadline
    is longer, so that a fault-free run never goes around a robot that is still thinking."""
    from world.scenario import build_scenario
    from swarm.net.supervisor import Supervisor

    scenario = build_scenario("random:12x12:seed=1", robots=2, steps=5, seed=0)
    assert Supervisor(scenario, "proposed").deadline_s == 1.0
    assert Supervisor(scenario, "binswarm").deadline_s == planner_class("binswarm").step_deadline_s > 1.0
    assert Supervisor(scenario, "binswarm", deadline_s=3.0).deadline_s == 3.0


def test_a_recorder_that_cannot_write_ends_the_launch_in_one_line(swarm_runner):
    """Not restarted in a loop: as root the early check lets /proc pass (root may write anywhere
    the permissions say), and the recorder itself reports it once; otherwise the check does."""
    import os

    code, _, err, _ = swarm_runner.launch("--record", "/proc/binswarm-cannot-write.mcap", "--steps", "5", timeout=30)
    lines = [x for x in err.strip().splitlines() if x.strip()]
    if os.geteuid() == 0:
        assert code == 1 and "the recorder cannot write /proc/binswarm-cannot-write.mcap" in lines[-1], err
        assert err.count("cannot write the recording") == 1  # started once
    else:
        assert code == 2 and len(lines) == 1 and "--record" in lines[0]


def test_an_interrupted_launch_leaves_its_result_and_stops_robots_elsewhere(swarm_runner):
    """Ctrl-C mid-run: a result marked interrupted with the steps so far and its plot; robots
    started by hand hear the launch end and stop at once instead of waiting out their timeout."""
    import json
    import os

    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    out, plot = swarm_runner.tmp / "partial.json", swarm_runner.tmp / "partial.png"
    sup = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--listen", ep, "--insecure",
                             "--external-robots", "--robots", "2", "--steps", "100000", "--map", "random:40x40:seed=1",
                             "--json", str(out), "--plot", str(plot), "--no-record")
    robots = [swarm_runner.start("robot", "--connect", ep, "--run", swarm_runner.run_id, "--id", str(k),
                                 "--timeout", "60") for k in range(2)]
    time.sleep(4.0)  # joined, and stepping
    assert sup.poll() is None
    t0 = time.monotonic()
    sup.send_signal(signal.SIGINT)
    _, err = sup.communicate(timeout=15)
    took = time.monotonic() - t0
    assert sup.returncode == 130, err[-2000:]
    assert "stopped (SIGINT) after step" in err.strip().splitlines()[-1]
    for r in robots:
        _, rerr = r.communicate(timeout=10)
        assert r.returncode == 0 and "the launch ended" in rerr, rerr[-1000:]
    assert time.monotonic() - t0 < 8 and took < 6, f"stopping took {took:.1f} s"
    doc = json.loads(out.read_text())
    assert doc["interrupted"] is True and doc["steps"] > 0
    assert all(len(r["path"]) == doc["steps"] + 1 for r in doc["robots"]) and len(doc["coverage"]) == doc["steps"] + 1
    assert plot.stat().st_size > 0 and os.path.getsize(out) > 0


def test_robots_start_a_window_at_a_time(monkeypatch):
    """At most start_window() robots are starting at once; one that comes up, or exits, lets the
    next one start, in id order, until all have been spawned."""
    from world.scenario import build_scenario
    from swarm.net import supervisor as S

    class Child:  # a child process that runs until told otherwise
        def __init__(self, role):
            self.role, self.returncode = role, None

        def poll(self):
            return self.returncode

    spawned: list[str] = []

    def spawn(self, role, argv):
        spawned.append(role)
        self.children.append(Child(role))
        return self.children[-1]

    monkeypatch.setattr(S.Supervisor, "spawn", spawn)
    monkeypatch.setattr(S, "start_window", lambda: 3)
    sup = S.Supervisor(build_scenario("random:12x12:seed=1", robots=7, steps=5, seed=0), "proposed")
    sup._unstarted = list(range(7))
    sup.spawn_robots()
    assert spawned == ["robot0", "robot1", "robot2"]
    sup.spawn_robots()
    assert len(spawned) == 3  # nobody came up yet
    sup.alive.add("robot1")
    sup.spawn_robots()
    assert spawned[3:] == ["robot3"]
    sup.children[0].returncode = 1  # robot0 died before it came up: its place goes too
    sup.spawn_robots()
    assert spawned[4:] == ["robot4"]
    sup.alive.update({"robot2", "robot3", "robot4"})
    sup.spawn_robots()
    assert spawned[5:] == ["robot5", "robot6"] and not sup._unstarted
