"""Probe: does a late zenoh-ext AdvancedSubscriber get every publisher's cached history while
live samples keep coming? The measurements behind the recorder's settings (docs/recording.md).

Four publisher sessions put on two keys each, every 2 ms, through a router on loopback; after
1 s a subscriber session declares an AdvancedSubscriber with history on ``probe/**`` and listens
for another second. A key is *bad* when what it received is not every sample from the oldest one
its cache still held when the subscriber came to the last one sent.

    python3 -m tools.probes.zenoh_ext_history --runs 6 [--late] [--recovery] [--cache N]
"""

from __future__ import annotations

import argparse
import collections
import threading
import time

import zenoh
import zenoh.ext as zext

from swarm.net.transport import free_port, loopback, session_config

PUBLISHERS, KEYS, PERIOD_S = 4, ("move", "token"), 0.002
SLACK = 10  # samples a publisher may put while the history query travels to it (20 ms)


def _publish(endpoint: str, k: int, cache: int, stop: threading.Event, sent: collections.Counter) -> None:
    session = zenoh.open(session_config("client", connect=[endpoint]))
    pubs = [zext.declare_advanced_publisher(
        session, f"probe/{k}/{name}", cache=zext.CacheConfig(cache),
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=0.1),
        publisher_detection=True) for name in KEYS]
    i = 0
    while not stop.is_set():
        for p in pubs:
            p.put(str(i).encode())
        i += 1
        sent[k] = i
        time.sleep(PERIOD_S)
    time.sleep(0.3)
    session.close()


def probe(late: bool, recovery: bool, cache: int) -> int:
    """One run: the number of keys (of 8) whose history or live samples went missing."""
    endpoint = loopback(free_port())
    router = zenoh.open(session_config("router", listen=[endpoint]))
    stop, sent = threading.Event(), collections.Counter()
    threads = [threading.Thread(target=_publish, args=(endpoint, k, cache, stop, sent)) for k in range(PUBLISHERS)]
    for t in threads:
        t.start()
    time.sleep(1.0)
    got: dict[str, list[int]] = collections.defaultdict(list)
    session = zenoh.open(session_config("client", connect=[endpoint]))
    sub = zext.declare_advanced_subscriber(
        session, "probe/**", lambda s: got[str(s.key_expr)].append(int(s.payload.to_bytes())),
        history=zext.HistoryConfig(detect_late_publishers=late, max_samples=cache),
        recovery=zext.RecoveryConfig(periodic_queries=None, heartbeat=True) if recovery else None)
    before = collections.Counter(sent)  # what each publisher had put when the history was asked for
    time.sleep(1.0)
    stop.set()
    for t in threads:
        t.join()
    sub.undeclare()
    session.close()
    router.close()
    bad = 0
    for k in range(PUBLISHERS):
        for name in KEYS:
            v = got.get(f"probe/{k}/{name}", [])
            oldest = max(0, before[k] - cache + SLACK)
            bad += not v or v[0] > oldest or v != list(range(v[0], v[0] + len(v))) or v[-1] < sent[k] - 2
    return bad


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--late", action="store_true", help="HistoryConfig(detect_late_publishers=True)")
    ap.add_argument("--recovery", action="store_true", help="RecoveryConfig(heartbeat=True)")
    ap.add_argument("--cache", type=int, default=1000, help="cache and history depth (samples a key)")
    args = ap.parse_args()
    bad = [probe(args.late, args.recovery, args.cache) for _ in range(args.runs)]
    print(f"late={args.late} recovery={args.recovery} cache={args.cache}: bad keys per run (of 8): {bad}")


if __name__ == "__main__":
    main()
