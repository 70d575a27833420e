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

Every wait here is bounded, so a run always ends: it finishes, or fails with one line. No step
event for :attr:`Supervisor.stall_limit_s` (derived from the deadline and the swarm size) is a
failure ("no progress since step K for S s"), and so is a swarm that never starts. After SIGTERM
or Ctrl-C the supervisor is gone within ``SIGNAL_EXIT_S`` whatever its children do (stopped,
blocked, ignoring SIGTERM): the children are continued, terminated and then killed in parallel,
the router's close is waited for a bounded time, and a last-resort timer kills what is left and
exits. The supervisor also accounts for what the swarm costs: each child's CPU time
(utime + stime from /proc, read from the zombie before it is reaped) and peak RSS (VmHWM, read
while it runs), see :meth:`Supervisor.resources`.
"""

from __future__ import annotations

import atexit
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
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarm.net import protocol as P
from swarm.net.faults import Fault
from swarm.net.recording_format import EXIT_CANNOT_WRITE, segment_path
from swarm.net.run_info import run_metadata
from swarm.planners.config import PlannerConfig
from swarm.core.result import RunResult
from world.scenario import Scenario
from swarm.net.children import EXIT_CANNOT_SERVE, KILL_WAIT_S, RELAY_FLUSH_S, Child, StderrRelay, wait_exit
from swarm.net.acl import access_control
from swarm.net.forkserver import FORK_ENV, ForkError, Forked, ForkServer, command_line
from swarm.net.credentials import Authority, Credentials, private_dir
from swarm.net.transport import (LEASE_ENV, RECORDER_WAIT_S, Bus, ConnectError, free_port, lease_for, loopback,
                                 open_session, parse_endpoint)

log = logging.getLogger(__name__)

STOP_GRACE_S = 1.2  # SIGTERM, then SIGKILL after this (a normal end)
SIGNAL_GRACE_S = 0.8  # the same after SIGTERM/Ctrl-C, to keep within SIGNAL_EXIT_S
SIGNAL_EXIT_S = 2.0  # the supervisor is gone this long after SIGTERM/Ctrl-C, whatever happens ...
WRITE_GRACE_S = 0.9  # ... or, once its children are stopped, this much later: the partial result and plot
CLOSE_WAIT_S = 0.3  # the router's close (zenoh may block on a peer that does not read)
MAX_RESTARTS = 5
SAMPLE_S = 1.0  # how often the children's CPU time and peak RSS are read
STALL_DEADLINES = 10  # no step progress for this many deadlines ...
STALL_PER_ROBOT_S = 0.25  # ... plus this per robot (a loaded machine's slowest steps) is a failure
DONE_WAIT_S = 3.0  # the world exited after the final step: its result must come within this
END_FLUSH_S = 0.05  # after announcing the end, before the children are stopped


#: What every child gets unless the user's environment says otherwise. numpy's OpenBLAS starts a
#: thread per core in every process that imports it; a swarm's processes do no BLAS work worth
#: threads and already outnumber the cores, and that pool is a third of the CPU a robot's imports
#: take (README, Speed).
CHILD_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def start_window() -> int:
    """How many robots may be starting at once: two per core (a start is mostly CPU: imports,
    the TLS handshake, the config query), so that the cores stay busy without thrashing."""
    return max(4, 2 * (os.cpu_count() or 1))


class LaunchError(RuntimeError):
    """The swarm failed; str() is the one-line reason."""


def new_run_id() -> str:
    return time.strftime("%Y%m%d-%H%M%S") + "-" + secrets.token_hex(3)


@dataclass
class Resources:
    """What a run cost, per role: CPU seconds (whole run; and between the first and the final step
    event, for the per-step figure) and each robot process's peak RSS."""

    cpu_s: dict[str, float]  # role group (supervisor, world, recorder, robots, rogue) -> CPU s, whole run
    step_cpu_s: dict[str, float]  # the same between the first and the final step event
    steps: int  # steps between those two events
    step_wall_s: float  # the wall time between them
    robot_hwm_kb: list[int]  # peak RSS of each robot process that was read

    @property
    def cpu_per_step_s(self) -> float:
        return sum(self.step_cpu_s.values()) / self.steps if self.steps > 0 else float("nan")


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
    foxglove: tuple[str, int] | None = None  # (host, port) of the live view's WebSocket server; None: none
    announce_view: bool = True  # say where the live view is once it listens (the bench does not)
    foxglove_fps: float | None = None  # the live view's frame rate; None: the viewer's own default
    faults: list[Fault] = field(default_factory=list)
    #: mutual TLS, the router's access control and signed messages (see swarm.net.credentials)
    secure: bool = True
    ca_dir: str | None = None  # the user's CA (`swarm credentials init`); None: a fresh one for this run
    keep_credentials: str | None = None  # write the run's credentials there and keep them
    #: stamped on every message of the run: another run's messages are refused even under the same id
    nonce: bytes = field(default_factory=lambda: secrets.token_bytes(P.NONCE_BYTES))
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
    #: no step progress for this long is a failure; None: derived from the deadline and the size
    stall_s: float | None = None
    progress_at: float | None = None  # when the step last advanced (None: no step event yet)
    seen_steps: dict[int, P.StepMsg] = field(default_factory=dict)  # every step event: an interrupted run's result
    _conts: list[tuple[float, Child]] = field(default_factory=list)  # (when, child) to SIGCONT
    _unstarted: list[int] = field(default_factory=list)  # robots still to spawn (spawn_robots)
    _connect: list[str] = field(default_factory=list)
    _workdir: Path | None = None
    _creds: Path | None = None  # the run's credentials directory (0700)
    _segments: int = 0
    _sampled_at: float = 0.0
    _cpu_first: tuple[int, float, dict[str, float]] | None = None  # (step, when, CPU per group) at the first step event
    _cpu_final: tuple[int, float, dict[str, float]] | None = None  # ... at the final one
    _self_cpu0: float = 0.0
    _self_cpu_s: float | None = None  # this process (supervisor + router threads) over the run
    _world_gone_at: float | None = None  # the world exited after the final step
    _closer: threading.Thread | None = None
    _relay: StderrRelay | None = None
    _forks: ForkServer | None = None  # where the robots are forked from (None: each is started anew)
    _outcome: int = 1  # launch's exit code for how run() ended (0, 1 failed, 130 stopped)

    def __post_init__(self) -> None:
        if self.deadline_s is None:
            self.deadline_s = self.planner.step_deadline_s

    @property
    def stall_limit_s(self) -> float:
        """How long the steps may stand still before the run fails: ``STALL_DEADLINES`` step
        deadlines (the world goes on without late robots after one), plus ``STALL_PER_ROBOT_S``
        per robot (on a loaded machine every process waits for a core), or ``stall_s``."""
        if self.stall_s is not None:
            return self.stall_s
        return STALL_DEADLINES * self.deadline_s + STALL_PER_ROBOT_S * self.scenario.robots

    @property
    def alive_per_step(self) -> dict[int, int]:
        """Step -> robots counted in (the single chain's hops), from the step events seen."""
        return {k: sum(ev.alive) for k, ev in self.seen_steps.items()}

    @property
    def metadata(self) -> dict[str, str]:
        """The run's description: the world starts from it, every recording keeps it."""
        return {**run_metadata(self.run_id, self.scenario, self.algorithm, self.config), "nonce": self.nonce.hex()}

    @property
    def planner(self) -> type:
        """The algorithm's planner class (its deadline and its one-off preparation)."""
        from swarm.planners import planner_class

        return planner_class(self.algorithm)

    # -- processes -------------------------------------------------------------------------
    @property
    def scheme(self) -> str:
        return "tls" if self.secure else "tcp"

    def endpoint(self) -> tuple[str, str]:
        """(listen endpoint, the endpoint local children connect to)."""
        if self.listen:
            host, port = parse_endpoint(self.listen)
            local = "127.0.0.1" if host in ("0.0.0.0", "::") else host
            return self.listen, f"{self.scheme}/{local}:{port}"
        ep = loopback(free_port(), self.scheme)
        return ep, ep

    def make_credentials(self, listen_host: str) -> Path:
        """The run's credentials in a private directory: the CA's certificate (never its key) and a
        certificate and key per process it starts, the router's valid for ``listen_host`` and
        loopback. With the user's CA (``ca_dir``), the certificates it issued to robots elsewhere
        are copied too (public), so that the recording carries every sender's."""
        ca = Authority.load(self.ca_dir) if self.ca_dir else Authority.new(f"binswarm run {self.run_id}")
        assert self._workdir is not None
        d = private_dir(self.keep_credentials or self._workdir / "credentials")
        Authority(ca.cert, None).save(d)
        roles = ["world", "recorder", *(["rogue"] if any(f.action == "garbage" for f in self.faults) else []),
                 *(["viewer"] if self.foxglove else [])]
        if not self.external_robots:
            roles += [P.role_of_robot(k) for k in range(self.scenario.robots)]
        ca.issue("supervisor", tuple(dict.fromkeys([listen_host, "127.0.0.1"]))).write(d)
        for role in roles:
            ca.issue(role).write(d)
        if self.ca_dir:
            for pem in Path(self.ca_dir).glob("robot*.pem"):
                if not (d / pem.name).exists():
                    shutil.copyfile(pem, d / pem.name)
        return d

    @property
    def child_env(self) -> dict[str, str]:
        return {**CHILD_ENV, **os.environ, LEASE_ENV: str(lease_for(self.scenario.robots))}

    def start_fork_server(self) -> None:
        """Start the server the robots are forked from (swarm.net.forkserver), so that its imports
        overlap with the router's and the other processes' start; off with BINSWARM_FORK=0."""
        if self.external_robots or os.environ.get(FORK_ENV, "1") == "0":
            return
        err = self._relay.pipe() if self._relay is not None else None
        try:
            self._forks = ForkServer(self.child_env, stderr=err, preload=(self.planner.__module__,))
        except (OSError, ForkError) as e:
            log.warning("no fork server (%s): robots start as new processes", e)
        finally:
            if err is not None:
                os.close(err)

    def spawn(self, role: str, argv: list[str]) -> Child:
        """Start ``swarm ARGV`` as ``role``: a robot forked from the fork server while it works,
        anything else (and a robot when it does not) as a new process."""
        err = self._relay.pipe() if self._relay is not None else None
        try:
            proc = self._forked(argv, err) if P.robot_of_role(role) is not None else None
            if proc is None:
                proc = subprocess.Popen(command_line(argv), stdin=subprocess.DEVNULL,
                                        stderr=err, start_new_session=True, env=self.child_env)
            child = Child(role, proc)
        finally:
            if err is not None:
                os.close(err)
        self.children.append(child)
        return child

    def _forked(self, argv: list[str], err: int | None) -> Forked | None:
        if self._forks is None:
            return None
        try:
            return self._forks.spawn(argv, err)
        except ForkError as e:
            log.warning("%s: robots start as new processes from now on", e)
            self._forks.close()
            self._forks = None
            return None

    def spawn_robots(self) -> None:
        """Start robots, in id order, while fewer than :func:`start_window` of them are starting
        (spawned, running, not yet alive on the bus). Started all at once, a hundred robots
        thrash two cores: each takes several times its CPU to import and open its TLS session,
        and some cannot open it within their connect timeout (README, Speed)."""
        if not self._unstarted:
            return
        starting = sum(1 for c in self.children if P.robot_of_role(c.role) is not None
                       and c.role not in self.alive and c.poll() is None)
        for _ in range(start_window() - starting):
            if not self._unstarted:
                break
            k = self._unstarted.pop(0)
            self.spawn(P.role_of_robot(k), self.robot_argv(k))

    def running(self, role: str) -> Child | None:
        for c in reversed(self.children):
            if c.role == role and c.poll() is None:
                return c
        return None

    def note(self, text: str) -> None:
        self.events.append(text)
        if self.progress:
            self.write_err("\n")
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
        meta = {**self.metadata, "segment": str(self._segments)}
        self.spawn("recorder", ["record", *self._connect, "--out", str(segment_path(self.record, self._segments)),
                                "--map", self.scenario.grid.source, "--meta", json.dumps(meta)])
        self._segments += 1

    def spawn_viewer(self) -> None:
        assert self.foxglove is not None
        host, port = self.foxglove
        fps = [] if self.foxglove_fps is None else ["--fps", str(self.foxglove_fps)]
        self.spawn("viewer", ["view", *self._connect, "--foxglove", f"{host}:{port}", *fps,
                              "--map", self.scenario.grid.source, "--meta", json.dumps(self.metadata)])

    def cannot_record(self) -> LaunchError:
        """A recorder that cannot write its file: restarting it would not help."""
        return LaunchError(f"the recorder cannot write {self.record} (see above); nothing to restart it for")

    def stop_children(self, grace: float = STOP_GRACE_S) -> None:
        """SIGTERM every child we started (after a SIGCONT: a stopped process cannot act on it),
        SIGKILL what is left after ``grace``; in parallel, so that it takes ``grace`` at most
        (plus the reaping of what was killed) however many children there are.

        After a finished run the recorder goes first and is given the chance to finish on its own
        (it stops once it has the run's done message) while the others are still there: a recorder
        that died near the end is restarted for it, and fetches the last steps from their caches
        (they wait for it, swarm.net.transport.RECORDER_WAIT_S). So the file ends with everything
        the run said. Otherwise it is stopped with the others.
        """
        self._conts.clear()
        if self.final_seen and self._outcome == 0:
            recorders = [c for c in self.children if c.role == "recorder"]
            if recorders and recorders[-1].poll() not in (None, 0, EXIT_CANNOT_WRITE):
                self.note(f"recorder exited (code {recorders[-1].poll()}) at the end: restarting it for the last steps")
                self.spawn_recorder()
                recorders = [c for c in self.children if c.role == "recorder"]
            viewers = [c for c in self.children if c.role == "viewer"]  # it ends on the result, as the recorder
            wait_exit(recorders + viewers, RECORDER_WAIT_S + grace if recorders else grace)
            self._stop([c for c in self.children if c.role not in ("recorder", "viewer")], grace)
            self._stop(recorders + viewers, grace)
        else:
            self._stop(self.children, grace)

    def _stop(self, children: list[Child], grace: float) -> None:
        live = [c for c in children if c.poll() is None]
        for c in live:
            c.signal(signal.SIGTERM)
            c.signal(signal.SIGCONT)
        live = wait_exit(live, grace)
        for c in live:
            c.sample(rss=False)
            c.signal(signal.SIGKILL)
        for c in wait_exit(live, KILL_WAIT_S):
            log.warning("%s (pid %d) is still there after SIGKILL", c.role, c.pid)

    def kill_all(self) -> None:
        """SIGKILL (and SIGCONT) every child not yet reaped, at once: the last resort."""
        for c in self.children:
            c.signal(signal.SIGKILL)
            c.signal(signal.SIGCONT)

    # -- accounting ------------------------------------------------------------------------
    def sample(self, rss: bool = True) -> None:
        """Read every running child's CPU time and peak RSS."""
        self._sampled_at = time.monotonic()
        for c in self.children:
            c.sample(rss)

    def cpu_by_group(self) -> dict[str, float]:
        """CPU seconds so far per role group (the robots summed), this process as "supervisor"."""
        out = {"supervisor": time.process_time() - self._self_cpu0 if self._self_cpu_s is None else self._self_cpu_s}
        for c in self.children:
            group = "robots" if P.robot_of_role(c.role) is not None else c.role
            out[group] = out.get(group, 0.0) + c.cpu_s
        return out

    def resources(self) -> Resources:
        """CPU per role group over the whole run and between the first and the final step event
        (the robots, world, recorder and rogue from /proc, the supervisor with its router threads
        from its own process time); peak RSS of each robot process."""
        total = self.cpu_by_group()
        first, final = self._cpu_first, self._cpu_final
        if first is None or final is None:
            steps, wall, per = 0, float("nan"), {k: float("nan") for k in total}
        else:
            steps, wall = final[0] - first[0], final[1] - first[1]
            per = {k: final[2].get(k, 0.0) - first[2].get(k, 0.0) for k in final[2]}
        hwm = [c.hwm_kb for c in self.children if P.robot_of_role(c.role) is not None and c.hwm_kb > 0]
        return Resources(total, per, steps, wall, hwm)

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
            child.signal(signal.SIGSTOP)
            self._conts.append((time.monotonic() + fault.duration_s, child))
            return
        child.reported = fault.action == "restart"  # a restart is not a death to report
        child.sample()
        child.signal(signal.SIGKILL)
        if wait_exit([child], 5.0):
            log.warning("fault %s: %s (pid %d) is still there after SIGKILL", fault, child.role, child.pid)
        if fault.action == "restart" and fault.robot is not None:
            self.spawn(fault.target, self.robot_argv(fault.robot))

    def tick(self) -> None:
        """Due SIGCONTs, and children that exited: deaths reported, world and recorder restarted."""
        now = time.monotonic()
        self.spawn_robots()
        for when, child in [c for c in self._conts if c[0] <= now]:
            child.signal(signal.SIGCONT)
            self._conts.remove((when, child))
        if now - self._sampled_at >= SAMPLE_S:
            self.sample()
        for c in self.children:
            if c.reported:
                continue
            code = c.poll()
            if code is None:
                continue
            c.reported = True
            if self.final_seen and c.role == "world":
                self._world_gone_at = now
            if self.final_seen or (code == 0 and c.role != "world"):
                continue
            if c.role == "world":
                if self.restarts.get("world", 0) >= MAX_RESTARTS:
                    raise LaunchError(f"the world exited with code {code} at step {self.step}, {MAX_RESTARTS} times")
                self.restarts["world"] = self.restarts.get("world", 0) + 1
                self.note(f"world exited (code {code}) at step {self.step}: restarting it from its snapshot")
                self.spawn_world(resume=True)
            elif c.role == "recorder" and code == EXIT_CANNOT_WRITE:
                raise self.cannot_record()
            elif c.role == "recorder":
                self.note(f"recorder exited (code {code}) at step {self.step}: recording into a new segment")
                self.spawn_recorder()
            elif c.role == "rogue":
                continue
            elif c.role == "viewer":
                self.note(f"the live viewer exited (code {code}) at step {self.step}: the run goes on without it")
            else:
                self.note(f"{c.role} died (code {code}) at step {self.step}; the swarm goes on without it")

    # -- the run ---------------------------------------------------------------------------
    def run(self) -> RunResult:
        """The whole run: every process started, watched and stopped; the result, or LaunchError
        (KeyboardInterrupt / Terminated pass through once everything is stopped)."""
        self._self_cpu0 = time.process_time()
        self._workdir = Path(tempfile.mkdtemp(prefix=f"binswarm-{self.run_id}-"))
        self._pending_faults = sorted([f for f in self.faults if f.action not in ("drop", "delay")],
                                      key=lambda f: f.step)
        _ACTIVE.append(self)
        bus: Bus | None = None
        grace = STOP_GRACE_S
        sys.stderr.flush()
        self._relay = StderrRelay()
        handlers = _redirect_log_handlers(self._relay.stream())
        try:
            self.start_fork_server()
            listen, local = self.endpoint()
            creds = acl = None
            if self.secure:
                self._creds = self.make_credentials(parse_endpoint(listen)[0])
                creds = Credentials.of(self._creds, "supervisor", check=False)
                acl = access_control(self.run_id, self.scenario.robots)
            try:
                router = open_session("router", listen=[listen], lease=lease_for(self.scenario.robots), creds=creds,
                                      acl=acl)
            except ConnectError as e:
                raise LaunchError(str(e)) from None
            bus = Bus(router, self.run_id, "supervisor", P.Limits(self.scenario.grid.obstacles.shape,
                                                                   self.scenario.robots, self.scenario.steps),
                      signer=creds.signer() if creds is not None else None, nonce=self.nonce)
            bus.watch_liveliness(P.key_alive_all(self.run_id))
            bus.subscribe(P.key_step(self.run_id), P.StepMsg)
            bus.subscribe(P.key_done(self.run_id), P.DoneMsg)
            self._connect = ["--connect", local, "--run", self.run_id,
                             *(["--credentials", str(self._creds)] if self._creds is not None else [])]
            if self.record:
                self.spawn_recorder()
                self.wait_for(bus, "recorder")
            if self.foxglove:
                self.spawn_viewer()
                self.wait_for(bus, "viewer")
                if self.announce_view:
                    self.write_err(f"live view: ws://{self.foxglove[0]}:{self.foxglove[1]} (in Foxglove: Open "
                                   "connection > Foxglove WebSocket; layout: tools/foxglove/layout.json)\n")
            for f in self.faults:
                if f.action == "garbage":  # started early so that it is ready at its step
                    self.spawn("rogue", ["rogue", *self._connect, "--key", f.target, "--from-step", str(f.step),
                                         "--robots", str(self.scenario.robots)])
            self.planner.prepare_telling(self.write_err, live=self.progress)
            self.spawn_world(resume=False)
            if self.external_robots:
                creds_arg = "--credentials DIR " if self.secure else ""
                log.warning("waiting for %d robots: %s=%d swarm robot %s--connect %s --run %s --id K (K = 0..%d%s)",
                            self.scenario.robots, LEASE_ENV, lease_for(self.scenario.robots), creds_arg, listen,
                            self.run_id, self.scenario.robots - 1,
                            "; DIR holds ca.pem, robotK.pem and robotK.key from `swarm credentials issue`"
                            if self.secure else "")
            else:
                self._unstarted = list(range(self.scenario.robots))
                self.spawn_robots()
            result = self.watch(bus)
            self._outcome = 0
            return result
        except (KeyboardInterrupt, Terminated):
            self._outcome, grace = 130, SIGNAL_GRACE_S
            raise
        finally:
            with _shielded() as deferred:
                try:
                    if self.progress:
                        self.write_err("\n")
                    self.sample()  # the last peak RSS of what still runs
                    if bus is not None and self._outcome != 0:  # a finished run's robots stop on its done
                        self.announce_end(bus)
                    self.stop_children(grace)
                    if self._forks is not None:
                        self._forks.close()
                        self._forks = None
                    self._self_cpu_s = time.process_time() - self._self_cpu0
                    if bus is not None:
                        self.close_bus(bus)
                    shutil.rmtree(self._workdir, ignore_errors=True)
                finally:
                    _ACTIVE.remove(self)
                    self.close_relay(handlers)
            if deferred and self._outcome != 130:  # a signal came while we were stopping
                _raise_for(deferred[0])

    def announce_end(self, bus: Bus) -> None:
        """Tell every robot, those started elsewhere too, that the launch ends (they stop at once
        instead of waiting out their timeout); then give the message a moment to leave."""
        reason = "stopped" if self._outcome == 130 else "failed"
        try:
            bus.publish(P.key_end(self.run_id), P.EndMsg(reason))
        except Exception as e:  # the router may be failing: the robots then time out on their own
            log.debug("could not announce the end: %s", e)
            return
        time.sleep(END_FLUSH_S)

    def partial_result(self) -> RunResult | None:
        """The run so far, from the step events seen (an interrupted run): the steps up to the last
        one seen in a row from 0, with coverage and the targets found recomputed on the ground
        truth; None before the first step."""
        from swarm.core.metrics import targets_found

        steps = 0
        while steps + 1 in self.seen_steps:
            steps += 1
        if 0 not in self.seen_steps:
            return None
        events = [self.seen_steps[k] for k in range(steps + 1)]
        paths = [[(int(e.positions[i][0]), int(e.positions[i][1])) for e in events] for i in range(self.scenario.robots)]
        died = {}  # robots out at the last step seen: since the step that began their last absence
        for i in range(self.scenario.robots):
            k = steps
            while k >= 0 and not events[k].alive[i]:
                k -= 1
            if k < steps:
                died[i] = k + 1
        g = self.scenario.grid
        found = targets_found([np.array(p) for p in paths], self.scenario.targets, g.obstacles.shape, steps)
        return RunResult(g.source, g.height, g.width, self.algorithm, self.scenario.seed, steps, paths,
                         [tuple(int(x) for x in t) for t in self.scenario.targets], found,
                         [float(e.coverage) for e in events], died, {"interrupted": True})

    def close_relay(self, handlers: list[tuple[logging.StreamHandler, object]]) -> None:
        """Pass on what the children left on stderr (bounded), then log to stderr directly again.
        If our stderr takes nothing (whoever reads it does not), `swarm launch` would block on its
        last line of a failed run: it is then given a second and ended with the run's exit code (a
        finished run writes its result and its plot, and nothing more to stderr)."""
        relay, self._relay = self._relay, None
        if relay is None:
            return
        flushed = relay.close(RELAY_FLUSH_S)
        for h, stream in handlers:
            h.setStream(stream)
        if not flushed and _INSTALLED and self._outcome != 0:
            _exit_later(1.0, lambda: self._outcome)

    def close_bus(self, bus: Bus) -> None:
        """Close the router's session, waiting ``CLOSE_WAIT_S`` at most: zenoh's close can block
        for as long as a peer does not read (stopped, or its socket full)."""
        self._closer = threading.Thread(target=bus.close, name="router-close", daemon=True)
        self._closer.start()
        self._closer.join(CLOSE_WAIT_S)
        if self._closer.is_alive():
            log.warning("the router's session did not close within %.1f s; exiting without waiting for it",
                        CLOSE_WAIT_S)
            _STUCK.append(self)

    def wait_for(self, bus: Bus, role: str) -> None:
        """Until ``role``'s token is up (the recorder then hears everything from step 0 on)."""
        deadline = time.monotonic() + self.join_timeout_s
        while role not in self.alive:
            self.tick()
            code = self.children[-1].poll() if self.children else None
            if role == "recorder" and code == EXIT_CANNOT_WRITE:
                raise self.cannot_record()
            if role == "viewer" and code == EXIT_CANNOT_SERVE:
                host, port = self.foxglove or ("?", 0)
                raise LaunchError(f"the live view cannot listen on {host}:{port} (see above)")
            if time.monotonic() > deadline or code not in (None, 0):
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
                self.spawn_robots()  # it is up: the next one may start
                if self.ready_at is None and all(P.role_of_robot(i) in self.alive for i in range(self.scenario.robots)):
                    self.ready_at = time.monotonic()
            elif not item.alive and role in self.alive:
                self.alive.discard(role)
            self.show()
            return None
        msg = item.env.msg
        if isinstance(msg, P.StepMsg):
            if self.progress_at is None or msg.step > self.step or (msg.final and not self.final_seen):
                self.progress_at = time.monotonic()
            self.step, self.coverage = msg.step, msg.coverage
            self.final_seen = msg.final
            self.seen_steps[msg.step] = msg
            if self._cpu_first is None or msg.final:
                self.sample(rss=msg.final)  # the robots exit on the final event: their last peak RSS
                snap = (msg.step, time.monotonic(), self.cpu_by_group())
                self._cpu_first = self._cpu_first or snap
                if msg.final:
                    self._cpu_final = snap
            while self._pending_faults and self._pending_faults[0].step <= msg.step and not msg.final:
                self.inject(self._pending_faults.pop(0))
            self.show()
        elif isinstance(msg, P.DoneMsg):
            if not msg.ok:
                raise LaunchError(msg.reason or "the world reported a failure")
            self.timing = msg.timing
            self.final_seen = True
            if self._cpu_final is None and self._cpu_first is not None:  # done overtook the final step event
                self.sample()
                self._cpu_final = (self.scenario.steps, time.monotonic(), self.cpu_by_group())
            return result_from_json(msg.result)
        return None

    def watch(self, bus: Bus) -> RunResult:
        while True:
            self.tick()
            self.check_progress()
            try:
                item = bus.inbox.get(timeout=0.05)
            except queue.Empty:
                continue
            result = self.handle(item)
            if result is not None:
                return result

    def check_progress(self) -> None:
        """LaunchError when the run stands still: no first step event within the join timeout
        plus the stall limit, no new step for the stall limit, or no result after the world
        ended."""
        now = time.monotonic()
        limit = self.stall_limit_s
        robots = len([a for a in self.alive if P.robot_of_role(a) is not None])
        up = f"robots up {robots}/{self.scenario.robots}"
        if self.progress_at is None:
            if now - self.started_at > self.join_timeout_s + limit:
                raise LaunchError(f"no step event within {now - self.started_at:.0f} s of the launch ({up}, "
                                  f"world {'up' if 'world' in self.alive else 'not up'})")
        elif self._world_gone_at is not None and now - self._world_gone_at > DONE_WAIT_S:
            raise LaunchError(f"the world exited after the final step ({self.step}) without publishing the result")
        elif now - self.progress_at > limit:
            what = "the final step's result" if self.final_seen else "progress"
            raise LaunchError(f"no {what} since step {self.step} for {now - self.progress_at:.0f} s "
                              f"(limit {limit:.0f} s; {up})")

    def show(self) -> None:
        if self.progress:
            total = self.scenario.steps
            robots = len([a for a in self.alive if a.startswith("robot")])
            self.write_err(f"\r{self.run_id}: step {self.step}/{total}  coverage {100 * self.coverage:5.1f} %  "
                           f"robots up {robots}/{self.scenario.robots}  ")

    def write_err(self, text: str) -> None:
        """To stderr, through the relay while there is one (so that it cannot block us)."""
        if self._relay is not None:
            self._relay.put(text.encode())
        else:
            sys.stderr.write(text)
            sys.stderr.flush()


def result_from_json(doc: dict) -> RunResult:
    died = {int(r["id"]): int(r["died_at"]) for r in doc["robots"] if "died_at" in r}
    return RunResult(doc["map"]["source"], int(doc["map"]["height"]), int(doc["map"]["width"]), doc["algorithm"],
                     int(doc["seed"]), int(doc["steps"]), [[tuple(c) for c in r["path"]] for r in doc["robots"]],
                     [tuple(t) for t in doc["targets"]], int(doc["targets_found"]), list(doc["coverage"]), died)


class Terminated(Exception):
    pass


_ACTIVE: list[Supervisor] = []  # supervisors whose run() is under way (the last-resort timer ends their children)
_STUCK: list[Supervisor] = []  # ... whose router did not close in time (see _exit_if_stuck)
_DEFERRED: list[int] | None = None  # while a supervisor stops its children: the signals that came meanwhile
_HARD_EXIT = threading.Event()
_INSTALLED: list[bool] = []  # install_signal_handlers() was called (the `swarm launch` process)


def _raise_for(signum: int) -> None:
    if signum == signal.SIGINT:
        raise KeyboardInterrupt("SIGINT")
    raise Terminated(signal.Signals(signum).name)


def _on_signal(signum, frame) -> None:  # noqa: ARG001
    """SIGTERM and SIGINT: unwind (Terminated, KeyboardInterrupt); in `swarm launch`, with a
    last-resort timer."""
    if _INSTALLED:
        _arm_hard_exit(signal.Signals(signum).name)
    if _DEFERRED is not None:  # the children are being stopped: let that finish
        _DEFERRED.append(signum)
        return
    _raise_for(signum)


def _arm_hard_exit(name: str) -> None:
    """After ``SIGNAL_EXIT_S`` (less a margin), kill every child still there and exit with 130,
    whatever the main thread is doing (blocked in zenoh, at interpreter shutdown, ...); if the
    run has unwound by then (its children stopped), ``WRITE_GRACE_S`` later, so that `swarm
    launch` can write the interrupted run's result and plot."""
    if _HARD_EXIT.is_set():
        return
    _HARD_EXIT.set()

    def fire() -> None:
        time.sleep(SIGNAL_EXIT_S - 0.3)
        if _ACTIVE:
            for sup in list(_ACTIVE):
                sup.kill_all()
        else:  # every run has unwound, its children stopped: let its partial result be written
            time.sleep(WRITE_GRACE_S)
        # one line if stderr takes it at once (nobody may be reading it: never wait for that)
        note = threading.Thread(target=os.write, args=(2, f"swarm launch: stopped ({name}); forced exit\n".encode()),
                                daemon=True)
        note.start()
        note.join(0.1)
        os._exit(130)

    threading.Thread(target=fire, name="hard-exit", daemon=True).start()


def _redirect_log_handlers(stream) -> list[tuple[logging.StreamHandler, object]]:
    """Point the root logger's stderr handlers at ``stream``; (handler, its stream) to restore."""
    out = []
    for h in logging.getLogger().handlers:
        if type(h) is logging.StreamHandler and h.stream in (sys.stderr, sys.__stderr__):
            out.append((h, h.setStream(stream)))
    return out


def _exit_later(delay: float, code) -> None:
    """``os._exit(code())`` after ``delay`` unless the process has ended by then (a daemon thread)."""
    def fire() -> None:
        time.sleep(delay)
        os._exit(code())

    threading.Thread(target=fire, name="exit-later", daemon=True).start()


class _shielded:
    """While a supervisor stops its children a signal must not cut that short: in the main
    thread, SIGINT and SIGTERM are only noted (the list it yields) until the block ends."""

    def __enter__(self) -> list[int]:
        global _DEFERRED
        self.outer = _DEFERRED is not None
        self.saved: dict[int, object] = {}
        if not self.outer:
            _DEFERRED = []
            if threading.current_thread() is threading.main_thread():
                for sig in (signal.SIGINT, signal.SIGTERM):
                    self.saved[sig] = signal.signal(sig, _on_signal)
        return _DEFERRED

    def __exit__(self, *exc) -> None:
        global _DEFERRED
        if not self.outer:
            for sig, handler in self.saved.items():
                signal.signal(sig, handler)
            _DEFERRED = None


def install_signal_handlers() -> None:
    """SIGTERM behaves like Ctrl-C: unwind, stop the children, exit; either one arms a timer that
    ends everything ``SIGNAL_EXIT_S`` later if that has not happened by then."""
    _INSTALLED.append(True)
    signal.signal(signal.SIGTERM, _on_signal)
    signal.signal(signal.SIGINT, _on_signal)


@atexit.register
def _exit_if_stuck() -> None:
    """A router session that did not close would end the interpreter badly (a zenoh thread
    waking up during finalisation aborts it): wait a little more, then exit with the run's code."""
    for sup in _STUCK:
        if sup._closer is not None:
            sup._closer.join(CLOSE_WAIT_S)
            if sup._closer.is_alive() and _INSTALLED:  # only `swarm launch`'s own process
                os._exit(sup._outcome)


def write_result(result: RunResult, path: str | os.PathLike) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    result.write(path)
