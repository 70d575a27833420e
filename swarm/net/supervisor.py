"""`swarm launch`: the supervisor. It hosts the Zenoh router (embedded: nothing else to run),
starts the recorder, the world and one process per robot, watches them through liveliness tokens
and their exit codes, shows progress, injects faults, restarts what must keep going, and stops
everything -- by PID: SIGTERM, then SIGKILL after ``STOP_GRACE_S`` -- on success, failure,
Ctrl-C or SIGTERM.

Children are started with ``subprocess`` (never fork a process that opened a Zenoh session)
in their own sessions, so a terminal's Ctrl-C reaches only the supervisor, which ends them.

What survives what: a robot that dies is reported and the swarm goes on without it; a world
that dies is restarted from its snapshot (up to ``MAX_RESTARTS`` times); a recorder that dies is
restarted into a new segment (``run.1.mcap``, ``run.2.mcap`` …, read back as one run).
"""

from __future__ import annotations

import json
import logging
import os
import queue
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from swarm.net import protocol as P
from swarm.net.faults import Fault
from swarm.net.recording_format import segment_path
from swarm.net.run_info import run_metadata
from swarm.planners.config import PlannerConfig
from swarm.core.result import RunResult
from world.scenario import Scenario
from swarm.net.transport import Bus, free_port, open_session, parse_endpoint

log = logging.getLogger(__name__)

STOP_GRACE_S = 1.2
MAX_RESTARTS = 5


class LaunchError(RuntimeError):
    """The swarm failed; str() is the one-line reason."""


def new_run_id() -> str:
    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)


@dataclass
class Child:
    role: str
    proc: subprocess.Popen
    reported: bool = False  # its exit has been handled


@dataclass
class Supervisor:
    scenario: Scenario
    algorithm: str
    config: PlannerConfig = field(default_factory=PlannerConfig)
    listen: str | None = None
    external_robots: bool = False
    run_id: str = field(default_factory=new_run_id)
    deadline_s: float | None = None  # None: the planner's step_deadline_s (1 s for all but binswarm)
    join_timeout_s: float = 60.0
    progress: bool = False
    record: str | None = None  # MCAP path; None: no recorder
    faults: list[Fault] = field(default_factory=list)
    #: signs every message of the run; reaches the processes through their environment only
    secret: bytes = field(default_factory=lambda: P.secret_from_env() or secrets.token_bytes(16))
    children: list[Child] = field(default_factory=list)
    alive: set[str] = field(default_factory=set)
    step: int = 0
    coverage: float = 0.0
    started_at: float = field(default_factory=time.monotonic)
    ready_at: float | None = None
    final_seen: bool = False
    timing: list[dict[str, float]] = field(default_factory=list)
    events: list[str] = field(default_factory=list)  # what happened, for the user and the tests
    restarts: dict[str, int] = field(default_factory=dict)
    fault_times: dict[str, float] = field(default_factory=dict)  # str(fault) -> when it was injected
    _pending_faults: list[Fault] = field(default_factory=list)
    _conts: list[tuple[float, int]] = field(default_factory=list)  # (when, pid) to SIGCONT
    _connect: list[str] = field(default_factory=list)
    _workdir: Path | None = None
    _segments: int = 0

    def __post_init__(self) -> None:
        if self.deadline_s is None:
            self.deadline_s = self.planner.step_deadline_s

    @property
    def metadata(self) -> dict[str, str]:
        """The run's description: the world starts from it, every recording keeps it."""
        return run_metadata(self.run_id, self.scenario, self.algorithm, self.config)

    @property
    def planner(self) -> type:
        """The algorithm's planner class (its deadline and its one-off preparation)."""
        from swarm.planners import planner_class

        return planner_class(self.algorithm)

    # -- processes -------------------------------------------------------------------------
    def endpoint(self) -> tuple[str, str]:
        """(listen endpoint, the endpoint local children connect to)."""
        if self.listen:
            host, port = parse_endpoint(self.listen)
            local = "127.0.0.1" if host in ("0.0.0.0", "::") else host
            return self.listen, f"tcp/{local}:{port}"
        port = free_port()
        ep = f"tcp/127.0.0.1:{port}"
        return ep, ep

    def spawn(self, role: str, argv: list[str]) -> Child:
        cmd = [sys.executable, "-m", "swarm.cli", *argv]
        env = {**os.environ, P.SECRET_ENV: self.secret.hex()}
        child = Child(role, subprocess.Popen(cmd, stdin=subprocess.DEVNULL, start_new_session=True, env=env))
        self.children.append(child)
        return child

    def running(self, role: str) -> Child | None:
        for c in reversed(self.children):
            if c.role == role and c.proc.poll() is None:
                return c
        return None

    def note(self, text: str) -> None:
        self.events.append(text)
        if self.progress:
            sys.stderr.write("\n")
        log.warning("%s", text)

    def spawn_world(self, resume: bool) -> None:
        assert self._workdir is not None
        self.spawn("world", ["world", *self._connect, "--deadline", str(self.deadline_s),
                             "--join-timeout", str(self.join_timeout_s),
                             "--snapshot", str(self._workdir / "world.snapshot"), *(["--resume"] if resume else []),
                             "--meta", json.dumps(self.metadata)])

    def robot_argv(self, k: int) -> list[str]:
        argv = ["robot", *self._connect, "--id", str(k), "--timeout", str(max(self.deadline_s * 10, self.join_timeout_s))]
        for f in self.faults:
            if f.action == "drop":
                argv += ["--drop-token", str(f.value)]
            elif f.action == "delay":
                argv += ["--delay-token", str(f.value)]
        return argv

    def spawn_recorder(self) -> None:
        assert self.record is not None
        meta = {**self.metadata, "secret": self.secret.hex(), "segment": str(self._segments)}
        self.spawn("recorder", ["record", *self._connect, "--out", str(segment_path(self.record, self._segments)),
                                "--map", self.scenario.grid.source, "--meta", json.dumps(meta)])
        self._segments += 1

    def stop_children(self) -> None:
        """SIGTERM every child we started, SIGKILL what is left after the grace period.

        The recorder goes last and is first given the chance to finish on its own (it stops
        after the run's done message), so the file ends with everything the run said.
        """
        for _, pid in self._conts:  # a stopped process cannot act on SIGTERM
            _signal(pid, signal.SIGCONT)
        recorder = [c for c in self.children if c.role == "recorder"]
        others = [c for c in self.children if c.role != "recorder"]
        self._stop(others)
        if self.final_seen:
            for c in recorder:
                try:
                    c.proc.wait(timeout=STOP_GRACE_S)
                except subprocess.TimeoutExpired:
                    pass
        self._stop(recorder)

    def _stop(self, children: list[Child]) -> None:
        for c in children:
            if c.proc.poll() is None:
                _signal(c.proc.pid, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for c in children:
            left = max(deadline - time.monotonic(), 0.01)
            try:
                c.proc.wait(timeout=left)
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait(timeout=1.0)

    # -- faults ----------------------------------------------------------------------------
    def inject(self, fault: Fault) -> None:
        self.fault_times[str(fault)] = time.monotonic()
        self.note(f"fault: {fault} (at step {self.step})")
        if fault.action == "garbage":
            return  # its rogue was started with the swarm and begins flooding at this step
        child = self.running(fault.target)
        if child is None:
            self.note(f"fault {fault}: no running {fault.target} to act on")
            return
        if fault.action == "stop":
            _signal(child.proc.pid, signal.SIGSTOP)
            self._conts.append((time.monotonic() + fault.duration_s, child.proc.pid))
            return
        child.reported = fault.action == "restart"  # a restart is not a death to report
        child.proc.kill()
        child.proc.wait(timeout=5)
        if fault.action == "restart" and fault.robot is not None:
            self.spawn(fault.target, self.robot_argv(fault.robot))

    def tick(self) -> None:
        """Due SIGCONTs, and children that exited: deaths reported, world and recorder restarted."""
        now = time.monotonic()
        for when, pid in [c for c in self._conts if c[0] <= now]:
            _signal(pid, signal.SIGCONT)
            self._conts.remove((when, pid))
        for c in self.children:
            code = c.proc.poll()
            if code is None or c.reported:
                continue
            c.reported = True
            if self.final_seen or (code == 0 and c.role != "world"):
                continue
            if c.role == "world":
                if self.restarts.get("world", 0) >= MAX_RESTARTS:
                    raise LaunchError(f"the world exited with code {code} at step {self.step}, {MAX_RESTARTS} times")
                self.restarts["world"] = self.restarts.get("world", 0) + 1
                self.note(f"world exited (code {code}) at step {self.step}: restarting it from its snapshot")
                self.spawn_world(resume=True)
            elif c.role == "recorder":
                self.note(f"recorder exited (code {code}) at step {self.step}: recording into a new segment")
                self.spawn_recorder()
            elif c.role == "rogue":
                continue
            else:
                self.note(f"{c.role} died (code {code}) at step {self.step}; the swarm goes on without it")

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> RunResult:
        listen, local = self.endpoint()
        router = open_session("router", listen=[listen])
        bus = Bus(router, self.run_id, "supervisor", P.Limits(self.scenario.grid.obstacles.shape,
                                                               self.scenario.robots, self.scenario.steps),
                  secret=self.secret)
        self._workdir = Path(tempfile.mkdtemp(prefix=f"binswarm-{self.run_id}-"))
        self._pending_faults = sorted([f for f in self.faults if f.action not in ("drop", "delay")],
                                      key=lambda f: f.step)
        try:
            bus.watch_liveliness(P.key_alive_all(self.run_id))
            bus.subscribe(P.key_step(self.run_id), P.StepMsg)
            bus.subscribe(P.key_done(self.run_id), P.DoneMsg)
            self._connect = ["--connect", local, "--run", self.run_id]
            if self.record:
                self.spawn_recorder()
                self.wait_for(bus, "recorder")
            for f in self.faults:
                if f.action == "garbage":  # started early so that it is ready at its step
                    self.spawn("rogue", ["rogue", *self._connect, "--key", f.target, "--from-step", str(f.step)])
            self.planner.prepare()
            self.spawn_world(resume=False)
            if self.external_robots:
                log.warning("waiting for %d robots: %s=%s swarm robot --connect %s --run %s --id K (K = 0..%d)",
                            self.scenario.robots, P.SECRET_ENV, self.secret.hex(), listen, self.run_id,
                            self.scenario.robots - 1)
            else:
                for k in range(self.scenario.robots):
                    self.spawn(P.role_of_robot(k), self.robot_argv(k))
            return self.watch(bus)
        finally:
            if self.progress:
                sys.stderr.write("\n")
            self.stop_children()
            bus.close()
            shutil.rmtree(self._workdir, ignore_errors=True)

    def wait_for(self, bus: Bus, role: str) -> None:
        """Until ``role``'s token is up (the recorder then hears everything from step 0 on)."""
        deadline = time.monotonic() + self.join_timeout_s
        while role not in self.alive:
            self.tick()
            if time.monotonic() > deadline or (self.children and self.children[-1].proc.poll() not in (None, 0)):
                raise LaunchError(f"the {role} did not start")
            try:
                self.handle(bus.inbox.get(timeout=0.1))
            except queue.Empty:
                pass

    def handle(self, item) -> RunResult | None:
        if item.alive is not None:
            role = item.key.rsplit("/", 1)[-1]
            if item.alive and role not in self.alive:
                self.alive.add(role)
                if self.ready_at is None and all(P.role_of_robot(i) in self.alive for i in range(self.scenario.robots)):
                    self.ready_at = time.monotonic()
            elif not item.alive and role in self.alive:
                self.alive.discard(role)
            self.show()
            return None
        msg = item.env.msg
        if isinstance(msg, P.StepMsg):
            self.step, self.coverage = msg.step, msg.coverage
            self.final_seen = msg.final
            while self._pending_faults and self._pending_faults[0].step <= msg.step and not msg.final:
                self.inject(self._pending_faults.pop(0))
            self.show()
        elif isinstance(msg, P.DoneMsg):
            if not msg.ok:
                raise LaunchError(msg.reason or "the world reported a failure")
            self.timing = msg.timing
            self.final_seen = True
            return result_from_json(msg.result)
        return None

    def watch(self, bus: Bus) -> RunResult:
        while True:
            self.tick()
            try:
                item = bus.inbox.get(timeout=0.05)
            except queue.Empty:
                continue
            result = self.handle(item)
            if result is not None:
                return result

    def show(self) -> None:
        if self.progress:
            total = self.scenario.steps
            robots = len([a for a in self.alive if a.startswith("robot")])
            sys.stderr.write(f"\r{self.run_id}: step {self.step}/{total}  coverage {100 * self.coverage:5.1f} %  "
                             f"robots up {robots}/{self.scenario.robots}  ")
            sys.stderr.flush()


def _signal(pid: int, sig: int) -> None:
    try:
        os.kill(pid, sig)
    except ProcessLookupError:
        pass


def result_from_json(doc: dict) -> RunResult:
    died = {int(r["id"]): int(r["died_at"]) for r in doc["robots"] if "died_at" in r}
    return RunResult(doc["map"]["source"], int(doc["map"]["height"]), int(doc["map"]["width"]), doc["algorithm"],
                     int(doc["seed"]), int(doc["steps"]), [[tuple(c) for c in r["path"]] for r in doc["robots"]],
                     [tuple(t) for t in doc["targets"]], int(doc["targets_found"]), list(doc["coverage"]), died)


class Terminated(Exception):
    pass


def install_signal_handlers() -> None:
    """SIGTERM behaves like Ctrl-C: unwind, stop the children, exit."""
    def handler(signum, frame):  # noqa: ARG001
        raise Terminated(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, handler)


def write_result(result: RunResult, path: str | os.PathLike) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    result.write(path)
