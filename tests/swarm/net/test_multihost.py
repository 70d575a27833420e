"""A swarm over three "hosts": network namespaces this test makes (as root), joined by veth pairs
on a bridge, with addresses that exist only inside them. The router and the world run in A; B
has a relay router (`swarm router`) that its two robots connect to; C's two robots connect to A
directly. Everything speaks mutual TLS with certificates from `swarm credentials`, so the ACL is
enforced where each robot connects: at B's relay for B's robots, at A for C's. The paths must be
`swarm sim`'s. Skipped, with the reason, where namespaces cannot be made.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import uuid

import pytest

SCENARIO = ("--map", "random:20x20:seed=6", "--robots", "4", "--steps", "40", "--seed", "3")


def sh(*cmd: str) -> None:
    subprocess.run(cmd, check=True, capture_output=True, timeout=10)


class Namespaces:
    """Three namespaces a, b, c; a bridge in a; b and c on it through veth pairs; lo up in each."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.names = {h: f"bsw{tag}{h}" for h in "abc"}
        self.net = f"10.{random.randint(200, 250)}.{random.randint(1, 254)}"
        self.ip = {"a": f"{self.net}.1", "b": f"{self.net}.2", "c": f"{self.net}.3"}
        self.made: list[str] = []

    def up(self) -> None:
        for h, ns in self.names.items():
            sh("ip", "netns", "add", ns)
            self.made.append(ns)
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        a = self.names["a"]
        sh("ip", "-n", a, "link", "add", "br0", "type", "bridge")
        sh("ip", "-n", a, "addr", "add", f"{self.ip['a']}/24", "dev", "br0")
        sh("ip", "-n", a, "link", "set", "br0", "up")
        for h in "bc":
            ns, peer = self.names[h], f"v{h}{self.names[h][-7:-1]}"
            sh("ip", "-n", a, "link", "add", peer, "type", "veth", "peer", "name", "eth0", "netns", ns)
            sh("ip", "-n", a, "link", "set", peer, "master", "br0")
            sh("ip", "-n", a, "link", "set", peer, "up")
            sh("ip", "-n", ns, "addr", "add", f"{self.ip[h]}/24", "dev", "eth0")
            sh("ip", "-n", ns, "link", "set", "eth0", "up")

    def down(self) -> None:
        for ns in reversed(self.made):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


@pytest.fixture
def hosts():
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2's `ip`")
    ns = Namespaces()
    try:
        ns.up()
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as e:
        ns.down()
        pytest.skip(f"cannot make network namespaces here: {getattr(e, 'stderr', b'') or e}")
    yield ns
    ns.down()


def test_robots_on_two_other_hosts_through_a_relay(hosts, swarm_runner, tmp_path):
    run = swarm_runner.run_id
    ca = tmp_path / "ca"
    swarm = [sys.executable, "-m", "swarm.cli"]
    sh(*swarm, "credentials", "init", str(ca))
    for k in range(4):
        sh(*swarm, "credentials", "issue", str(ca), "--role", f"robot{k}")
    sh(*swarm, "credentials", "issue", str(ca), "--role", "router", "--host", hosts.ip["b"])
    main, relay = f"tls/{hosts.ip['a']}:7447", f"tls/{hosts.ip['b']}:7448"

    def start(host: str, *argv: str) -> subprocess.Popen:
        p = subprocess.Popen(["ip", "netns", "exec", hosts.names[host], *swarm, *argv], cwd=tmp_path,
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
        swarm_runner.procs.append(p)  # ended at teardown, by its process group
        return p

    out = tmp_path / "result.json"
    launch = start("a", "launch", *SCENARIO, "--run", run, "--credentials", str(ca), "--listen", main,
                   "--external-robots", "--quiet", "--no-record", "--json", str(out), "--join-timeout", "60")
    router = start("b", "router", "--credentials", str(ca), "--listen", relay, "--connect", main, "--run", run,
                   "--robots", "4")
    time.sleep(1.0)
    robots = [start("b" if k < 2 else "c", "robot", "--credentials", str(ca), "--connect", relay if k < 2 else main,
                    "--run", run, "--id", str(k), "--timeout", "60") for k in range(4)]
    try:
        _, err = launch.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        launch.kill()
        _, err = launch.communicate()
        pytest.fail(f"the multi-host launch timed out\n{err[-3000:]}")
    for p in robots:
        p.wait(timeout=15)
    router.send_signal(signal.SIGTERM)
    router.wait(timeout=10)
    assert launch.returncode == 0, err[-3000:]
    assert all(p.returncode == 0 for p in robots), [p.communicate()[1][-500:] for p in robots]
    assert json.loads(out.read_text()) == swarm_runner.sim(*SCENARIO)


def test_a_robot_with_the_wrong_credentials_is_told_so_in_one_line(hosts, swarm_runner, tmp_path):
    """Robot 1 of host C holds a certificate of another CA: it exits 1 with one line; the launch
    fails with one line naming the robots that never joined."""
    run = swarm_runner.run_id
    swarm = [sys.executable, "-m", "swarm.cli"]
    ca, other = tmp_path / "ca", tmp_path / "other"
    sh(*swarm, "credentials", "init", str(ca))
    sh(*swarm, "credentials", "init", str(other))
    sh(*swarm, "credentials", "issue", str(other), "--role", "robot1")
    main = f"tls/{hosts.ip['a']}:7447"

    def start(host: str, *argv: str) -> subprocess.Popen:
        p = subprocess.Popen(["ip", "netns", "exec", hosts.names[host], *swarm, *argv], cwd=tmp_path,
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             start_new_session=True)
        swarm_runner.procs.append(p)
        return p

    launch = start("a", "launch", "--robots", "2", "--steps", "5", "--run", run, "--credentials", str(ca),
                   "--listen", main, "--external-robots", "--quiet", "--no-files", "--no-record", "--join-timeout", "12")
    time.sleep(1.0)
    robot = start("c", "robot", "--credentials", str(other), "--connect", main, "--run", run, "--id", "1",
                  "--timeout", "3")
    _, robot_err = robot.communicate(timeout=60)
    _, launch_err = launch.communicate(timeout=60)
    assert robot.returncode == 1
    line = [x for x in robot_err.splitlines() if x.strip()]
    assert len(line) == 1 and "certificate" in line[0] and "CA" in line[0], robot_err
    assert launch.returncode == 1
    assert "never joined" in launch_err.splitlines()[-1], launch_err[-2000:]
