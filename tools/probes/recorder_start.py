"""Probe: how soon a freshly started `swarm record` is listening, from its spawn to its
liveliness token (which it declares once its subscriber and history query are out), through a
router like the supervisor's: mutual TLS and the run's ACL, or plain TCP with ``--insecure``.

    python3 -m tools.probes.recorder_start [--insecure] [--map random:40x40:seed=1] [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from swarm.net import protocol as P
from swarm.net.acl import access_control
from swarm.net.credentials import Authority, Credentials
from swarm.net.transport import free_port, loopback, open_session

RUN = "probe"


def start_times(secure: bool, map_spec: str, runs: int) -> list[float]:
    """Seconds from each recorder's spawn to its token, ``runs`` recorders one after another."""
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        creds = None
        if secure:
            ca = Authority.new("probe")
            Authority(ca.cert, None).save(d)
            for role, hosts in (("supervisor", ("127.0.0.1",)), ("recorder", ())):
                ca.issue(role, hosts).write(d)
            creds = Credentials.of(d, "supervisor", check=False)
        endpoint = loopback(free_port(), "tls" if secure else "tcp")
        router = open_session("router", listen=[endpoint], creds=creds,
                              acl=access_control(RUN, 1) if secure else None)
        out = []
        try:
            for i in range(runs):
                seen: list[float] = []
                sub = router.liveliness().declare_subscriber(
                    P.key_alive(RUN, "recorder"),
                    lambda s: seen.append(time.monotonic()) if s.kind == zenoh.SampleKind.PUT else None)
                t0 = time.monotonic()
                child = subprocess.Popen([sys.executable, "-m", "swarm.cli", "record", "--connect", endpoint, "--run",
                                          RUN, "--out", str(d / f"r{i}.mcap"), "--map", map_spec, "--meta",
                                          json.dumps({"run": RUN}), *(["--credentials", tmp] if secure else [])])
                while not seen and time.monotonic() - t0 < 10:
                    time.sleep(0.002)
                child.terminate()
                child.wait(10)
                sub.undeclare()
                if seen:
                    out.append(seen[0] - t0)
        finally:
            router.close()
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--insecure", action="store_true")
    ap.add_argument("--map", default="random:40x40:seed=1")
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    times = start_times(not args.insecure, args.map, args.runs)
    print(f"{'insecure' if args.insecure else 'secured'}, {args.map}: recorder listening after "
          + ", ".join(f"{t:.3f}" for t in times) + f" s (median {statistics.median(times):.3f} s)")


if __name__ == "__main__":
    main()
