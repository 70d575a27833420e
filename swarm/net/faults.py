"""Fault specs for `swarm launch --fault` (pure parsing; the supervisor carries them out).

    kill:robotK@STEP            SIGKILL robot K when step STEP begins
    stop:robotK@STEP:DURs       SIGSTOP robot K, SIGCONT after DUR seconds
    restart:robotK@STEP         SIGKILL robot K, then start a fresh process for it
    kill:world@STEP             SIGKILL the world (the supervisor restarts it from its snapshot)
    kill:recorder@STEP          SIGKILL the recorder (the supervisor starts a new segment)
    garbage:KEY|all@STEP        from STEP on, a rogue client floods KEY (a key expression under the
                                run, e.g. robot/1/obs) or every key with malformed and forged messages
    drop:vbin:P                 every robot loses each decision token it hands on with probability P
    delay:vbin:MS               every robot delays each decision token by MS milliseconds
"""

from __future__ import annotations

import re
from dataclasses import dataclass


class FaultSpecError(ValueError):
    """A malformed --fault; str() names the spec and what is wrong."""


@dataclass(frozen=True)
class Fault:
    """One parsed fault; ``str()`` gives back its spec."""

    action: str  # kill | stop | restart | garbage | drop | delay
    target: str  # robotK | world | recorder | a key | all | vbin
    step: int = 0
    duration_s: float = 0.0
    value: float = 0.0  # drop probability or delay in ms

    @property
    def robot(self) -> int | None:
        m = re.fullmatch(r"robot(\d+)", self.target)
        return int(m.group(1)) if m else None

    def __str__(self) -> str:
        if self.action in ("drop", "delay"):
            return f"{self.action}:vbin:{self.value:g}"
        extra = f":{self.duration_s:g}s" if self.action == "stop" else ""
        return f"{self.action}:{self.target}@{self.step}{extra}"


_PROCESS = re.compile(r"^(kill|restart):(robot\d+|world|recorder)@(\d+)$")
_STOP = re.compile(r"^stop:(robot\d+)@(\d+):(\d+(?:\.\d+)?)s$")
_GARBAGE = re.compile(r"^garbage:([A-Za-z0-9_/*-]+)@(\d+)$")
_CHAIN = re.compile(r"^(drop|delay):vbin:(\d+(?:\.\d+)?)$")


def parse_fault(spec: str, robots: int | None = None) -> Fault:
    """One ``--fault`` value as a Fault; with ``robots``, a robot id must exist (robotK is id K)."""
    text = spec.strip()
    if m := _PROCESS.match(text):
        action, target, step = m.group(1), m.group(2), int(m.group(3))
        if action == "restart" and not target.startswith("robot"):
            raise FaultSpecError(f"--fault {spec!r}: restart takes a robot (the world and the recorder restart "
                                 "by themselves after kill)")
        fault = Fault(action, target, step)
    elif m := _STOP.match(text):
        fault = Fault("stop", m.group(1), int(m.group(2)), float(m.group(3)))
        if fault.duration_s <= 0:
            raise FaultSpecError(f"--fault {spec!r}: the stop duration must be > 0")
    elif m := _GARBAGE.match(text):
        fault = Fault("garbage", m.group(1), int(m.group(2)))
    elif m := _CHAIN.match(text):
        fault = Fault(m.group(1), "vbin", value=float(m.group(2)))
        if fault.action == "drop" and not 0 <= fault.value <= 1:
            raise FaultSpecError(f"--fault {spec!r}: a drop probability is between 0 and 1")
    else:
        raise FaultSpecError(f"--fault {spec!r}: expected kill:robotK@STEP, stop:robotK@STEP:DURs, "
                             "restart:robotK@STEP, kill:world@STEP, kill:recorder@STEP, garbage:KEY|all@STEP, "
                             "drop:vbin:P or delay:vbin:MS")
    if robots is not None and fault.robot is not None and fault.robot >= robots:
        raise FaultSpecError(f"--fault {spec!r}: there is no robot {fault.robot} (robots 0..{robots - 1})")
    return fault
