"""The Zenoh edge: safe session configs, free ports, and a small bus wrapper.

Zenoh's default config scouts over UDP multicast and listens on every interface. Nothing here
ever does: multicast and gossip scouting are off and every endpoint is explicit, 127.0.0.1
unless the user passes another. Shared memory is off (it grows the router and leaves files in
/dev/shm) and the lease is 1 s, so a frozen process is noticed within about a second.

Every publisher is one of zenoh-ext's advanced publishers: it numbers its samples and keeps the
last ones in a bounded cache (:func:`cache_size`), from which a restarted recorder fetches what
it missed (swarm.net.recorder).
"""

from __future__ import annotations

import json
import os
import logging
import queue
import socket
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import zenoh
import zenoh.ext as zext

from swarm.net import protocol
from swarm.net.credentials import Credentials
from swarm.net.protocol import Encoder, Envelope, Freshness, Limits, ProtocolError, Signer

log = logging.getLogger(__name__)

LEASE_MS = 1000
#: The lease a process advertises, in ms, when the supervisor sets one (:func:`lease_for`).
LEASE_ENV = "BINSWARM_LEASE_MS"


def lease_for(robots: int) -> int:
    """The lease of a swarm of ``robots``: 1 s, longer from 40 robots on (25 ms a robot: 3.2 s for
    128). Zenoh's keep-alives run on threads that share the cores with every process of the swarm;
    with a hundred runnable processes on two cores one can wait for a core longer than a second,
    and a 1 s lease then reports a live robot gone (measured at 128 robots on this 2-core box:
    robots "back" at step 0 after a lapsed lease). A frozen robot is noticed a lease late."""
    return max(LEASE_MS, 25 * robots)


def lease_ms() -> int:
    """This process's lease: ``BINSWARM_LEASE_MS`` (100 ms to 60 s) when set, else 1 s."""
    text = os.environ.get(LEASE_ENV, "").strip()
    if not text:
        return LEASE_MS
    if not text.isdigit() or not 100 <= int(text) <= 60_000:
        raise ValueError(f"{LEASE_ENV}={text!r}: expected a lease in ms, 100 to 60000")
    return int(text)


#: A publisher's cache holds about CACHE_BYTES of its latest messages, CACHE_MIN to CACHE_MAX of
#: them. What a restarted recorder fetches is what its predecessor had not yet written (30 ms,
#: swarm.net.recorder) and what was sent before the world noticed it gone and waited
#: (swarm.net.world). Tokens are the tightest: 9 of 13 KB (40x40) cover 30 ms at the fastest steps
#: (7-8 ms, 4 robots), and a large token (80 KB on 100x100) costs no more than a third of a megabyte
#: a key.
CACHE_BYTES, CACHE_MIN, CACHE_MAX = 1 << 17, 4, 32
#: The declared publishers a process keeps; the least recently used one goes beyond that. Under
#: local chains a robot sends a part to each of a few dozen neighbours a step (27 at 128 robots on
#: 100x100); with 8 kept, declaring and undeclaring them every step stalled that swarm.
PUBLISHERS_MAX = 64
#: How long a process waits, at most, for a recorder that went away (it is being restarted) while
#: it still holds in its caches what that recorder missed: the world before each step, the world
#: and the robots before they exit at the run's end.
RECORDER_WAIT_S = 5.0
#: ... and once the recorder is back, how long it stays: the recorder's history query reached it
#: before the recorder's liveliness token did, and its replies must leave before the session closes.
RECORDER_SETTLE_S = 0.3


def cache_size(payload_bytes: int) -> int:
    """Messages a publisher caches, from the size of its first one (:data:`CACHE_BYTES`)."""
    return max(CACHE_MIN, min(CACHE_MAX, CACHE_BYTES // max(payload_bytes, 1)))


def declare_publisher(session: zenoh.Session, key: str, first_payload: int) -> Any:
    """A reliable, blocking advanced publisher on ``key`` with a cache and sequence numbers (for
    miss detection; no heartbeats: the recorder does not ask for recovery, see swarm.net.recorder)."""
    return zext.declare_advanced_publisher(
        session, key, congestion_control=zenoh.CongestionControl.BLOCK, reliability=zenoh.Reliability.RELIABLE,
        cache=zext.CacheConfig(cache_size(first_payload),
                               replies_config=zext.RepliesConfig(congestion_control=zenoh.CongestionControl.BLOCK)),
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=None))


SCHEMES = ("tcp", "tls")


def parse_endpoint(endpoint: str) -> tuple[str, int]:
    """'tcp/IP:PORT' or 'tls/IP:PORT' -> (IP, PORT): the endpoints a run listens on or connects to
    (tls: a secured run's, tcp: an --insecure one's)."""
    scheme, _, rest = endpoint.partition("/")
    if scheme not in SCHEMES or ":" not in rest:
        raise ValueError(f"endpoint {endpoint!r}: expected tls/IP:PORT (or tcp/IP:PORT for an insecure run)")
    host, _, port = rest.rpartition(":")
    if not port.isdigit() or not 0 <= int(port) <= 65535 or not host:
        raise ValueError(f"endpoint {endpoint!r}: expected tls/IP:PORT (or tcp/IP:PORT for an insecure run)")
    return host.strip("[]"), int(port)


def scheme_of(endpoint: str) -> str:
    return endpoint.partition("/")[0]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago (bind to 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def loopback(port: int, scheme: str = "tcp") -> str:
    return f"{scheme}/127.0.0.1:{port}"


def session_config(mode: str, listen: list[str] | None = None, connect: list[str] | None = None,
                   connect_timeout_ms: int = 10_000, lease: int | None = None, creds: Credentials | None = None,
                   acl: dict | None = None) -> zenoh.Config:
    """A Zenoh config with only the given endpoints: no scouting, no shared memory, a lease of
    ``lease`` ms (None: :func:`lease_ms`) with four keep-alives in it; mutual TLS with ``creds``
    (its tls/ endpoints), and the router's ``acl`` (:func:`swarm.net.acl.access_control`)."""
    if mode not in ("router", "client", "peer"):
        raise ValueError(f"zenoh mode {mode!r}")
    conf: dict[str, Any] = {
        "mode": mode,
        "listen": {"endpoints": list(listen or [])},
        "connect": {"endpoints": list(connect or []), "timeout_ms": connect_timeout_ms},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {"tx": {"lease": lease_ms() if lease is None else lease, "keep_alive": 4}},
                      "shared_memory": {"enabled": False}},
    }
    if creds is not None:
        conf["transport"]["link"]["tls"] = creds.tls(listening=bool(listen), connecting=bool(connect))
    if acl is not None:
        conf["access_control"] = acl
    return zenoh.Config.from_json5(json.dumps(conf))


class ConnectError(RuntimeError):
    """A session that could not be opened; str() is one line saying why, as far as it can be told."""


def open_session(mode: str, listen: list[str] | None = None, connect: list[str] | None = None,
                 lease: int | None = None, creds: Credentials | None = None, acl: dict | None = None,
                 connect_timeout_ms: int = 10_000) -> zenoh.Session:
    """A session (:func:`session_config`), or ConnectError: a router that is not there, or that
    refuses this process's certificate (then :func:`diagnose` says which side is at fault)."""
    try:
        return zenoh.open(session_config(mode, listen, connect, connect_timeout_ms, lease, creds, acl))
    except zenoh.ZError as e:
        where = ", ".join(connect or listen or [])
        if connect and creds is not None and all(scheme_of(c) == "tls" for c in connect):
            raise ConnectError(f"cannot join {where}: {diagnose(connect[0], creds)}") from None
        reason = str(e).split(" at /", 1)[0].strip()
        raise ConnectError(f"cannot {'join' if connect else 'listen on'} {where}: {reason}") from None


def diagnose(endpoint: str, creds: Credentials, timeout: float = 3.0) -> str:
    """Why a TLS connection to ``endpoint`` fails, told by a handshake of Python's own (only after
    Zenoh's failed): no router there, a router whose certificate is not from our CA or not for
    that address, or a router that refuses our certificate."""
    import ssl  # only on this path: a robot that connects never loads it

    from swarm.net.credentials import CredentialError

    try:
        creds.check()
    except CredentialError as e:
        return str(e)
    host, port = parse_endpoint(endpoint)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_3
    try:
        ctx.load_verify_locations(cafile=str(creds.ca))
        ctx.load_cert_chain(str(creds.cert), str(creds.key))
    except (OSError, ssl.SSLError) as e:
        return f"its credentials in {creds.directory} cannot be used ({e})"
    try:
        with socket.create_connection((host, port), timeout=timeout) as raw:
            with ctx.wrap_socket(raw, server_hostname=host) as tls:
                tls.settimeout(timeout)
                tls.recv(1)  # a refused client certificate shows after the handshake (TLS 1.3)
    except ssl.SSLCertVerificationError as e:
        return (f"the router's certificate is not from the CA in {creds.ca} ({e.verify_message}): it serves "
                "another run or another CA")
    except ssl.SSLError as e:
        return (f"the router refused the certificate of {creds.role} ({e.reason or e}): it is not from "
                f"the run's CA ({creds.ca} is another CA), or the run does not admit {creds.role}")
    except (socket.timeout, TimeoutError):
        return "the router accepted the connection but the session did not open in time"
    except OSError as e:
        return f"no router answers there ({e.strerror or e})"
    return "the TLS handshake succeeds, but Zenoh could not open a session"


def join(connect: list[str], run: str, role: str, creds: Credentials | None = None,
         nonce: bytes | None = None, limits: Limits = Limits(), timeout_s: float = 10.0) -> "Bus":
    """A client's bus on ``run`` as ``role``: mutual TLS and signed messages with ``creds``
    (a secured run), plain TCP without (an --insecure one). ConnectError if it cannot join
    within ``timeout_s``."""
    session = open_session("client", connect=connect, creds=creds, connect_timeout_ms=int(1000 * timeout_s))
    return Bus(session, run, role, limits, signer=creds.signer() if creds is not None else None, nonce=nonce)


@dataclass
class Inbound:
    """One received, validated message (or a liveliness change when ``alive`` is not None)."""

    key: str
    env: Envelope | None
    alive: bool | None = None
    received_ns: int = 0


class DropLog:
    """Counts dropped messages and logs at most once per sender every ``interval`` seconds."""

    def __init__(self, name: str, interval: float = 30.0) -> None:
        self.name, self.interval = name, interval
        self.counts: dict[str, int] = {}
        self._last: dict[str, float] = {}
        self._lock = threading.Lock()

    def drop(self, key: str, payload: bytes, error: ProtocolError) -> None:
        sender = _sender_hint(payload) or key
        with self._lock:
            self.counts[sender] = self.counts.get(sender, 0) + 1
            now = time.monotonic()
            if now - self._last.get(sender, -1e9) >= self.interval:
                self._last[sender] = now
                log.warning("%s: dropped a message on %s from %s: %s (%d dropped from it so far)",
                            self.name, key, sender, error, self.counts[sender])

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _sender_hint(payload: bytes) -> str | None:
    try:
        env = protocol.unpack_envelope(payload)
        s = env.get("sender")
        return s[:40] if isinstance(s, str) else None
    except ProtocolError:
        return None


class Bus:
    """A session plus the run's encoder: publish messages, receive validated ones on a queue.

    Zenoh runs callbacks on its own threads; they only validate and enqueue, so the process's
    logic stays in one thread and needs no locks.
    """

    def __init__(self, session: zenoh.Session, run: str, sender: str, limits: Limits = Limits(),
                 signer: Signer | None = None, nonce: bytes | None = None) -> None:
        self.session, self.run, self.sender = session, run, sender
        self.limits = limits
        self.signer = signer
        incarnation = time.time_ns()
        self.encoder = Encoder(run, sender, signer=signer, incarnation=incarnation)
        # Queries and replies are not published samples (a recorder never sees them): they count
        # on their own, so the published sequence has no holes and gaps mean lost messages.
        self.rpc_encoder = Encoder(run, sender, signer=signer, incarnation=incarnation)
        self.nonce: bytes | None = None
        self.fresh = Freshness()
        if nonce is not None:
            self.set_nonce(nonce)
        self.inbox: "queue.Queue[Inbound]" = queue.Queue()
        self.drops = DropLog(sender)
        self._handles: list[Any] = []
        self._publishers: OrderedDict[str, Any] = OrderedDict()  # key -> publisher, least recently used first
        self._closed = False
        # what this process received (samples, liveliness changes, query replies), valid or not
        self.rx_bytes = 0
        self.rx_msgs = 0
        self._rx_lock = threading.Lock()

    def set_nonce(self, nonce: bytes) -> None:
        """The run's nonce (from the launch, or from the world's config): stamped on every message
        from now on, and required of every one received."""
        self.nonce = self.encoder.nonce = self.rpc_encoder.nonce = nonce

    def _received(self, nbytes: int) -> None:
        with self._rx_lock:
            self.rx_bytes += nbytes
            self.rx_msgs += 1

    def received(self) -> tuple[int, int]:
        """(bytes, messages) received so far."""
        with self._rx_lock:
            return self.rx_bytes, self.rx_msgs

    def publish(self, key: str, msg: Any) -> bytes:
        """Encode and put ``msg`` on ``key``, through the key's advanced publisher (declared on
        first use, kept while it is among the :data:`PUBLISHERS_MAX` most recently used)."""
        payload = self.encoder.encode(msg)
        try:
            self._publisher(key, len(payload)).put(payload)
        except zenoh.ZError as e:  # closing
            if not self._closed:
                raise
            log.debug("put after close dropped: %s", e)
        return payload

    def _publisher(self, key: str, first_payload: int) -> Any:
        pub = self._publishers.get(key)
        if pub is not None:
            self._publishers.move_to_end(key)
            return pub
        pub = self._publishers[key] = declare_publisher(self.session, key, first_payload)
        if len(self._publishers) > PUBLISHERS_MAX:
            _, old = self._publishers.popitem(last=False)
            try:
                old.undeclare()
            except zenoh.ZError as e:
                log.debug("undeclare: %s", e)
        return pub

    def subscribe(self, key: str, expect: type | tuple[type, ...] | None = None,
                  on: Callable[[Inbound], None] | None = None) -> None:
        """Validated samples on ``key`` go to the inbox (or to ``on``); invalid ones are dropped."""
        sink = on or self.inbox.put

        def callback(sample: zenoh.Sample) -> None:
            k = str(sample.key_expr)
            payload = sample.payload.to_bytes()
            self._received(len(payload))
            try:
                env = protocol.decode(payload, self.run, k, self.limits, expect, nonce=self.nonce)
                self.fresh.check(k, env)
            except ProtocolError as e:
                self.drops.drop(k, payload, e)
                return
            sink(Inbound(k, env, received_ns=time.time_ns()))

        self._handles.append(self.session.declare_subscriber(key, callback))

    def watch_liveliness(self, key: str, on: Callable[[Inbound], None] | None = None) -> None:
        sink = on or self.inbox.put

        def callback(sample: zenoh.Sample) -> None:
            self._received(0)
            sink(Inbound(str(sample.key_expr), None, sample.kind == zenoh.SampleKind.PUT, time.time_ns()))

        self._handles.append(self.session.liveliness().declare_subscriber(key, callback, history=True))

    def declare_alive(self, role: str) -> None:
        self._handles.append(self.session.liveliness().declare_token(protocol.key_alive(self.run, role)))

    def serve(self, key: str, handler: Callable[[zenoh.Query], None]) -> None:
        self._handles.append(self.session.declare_queryable(key, handler))

    def request(self, query: zenoh.Query, expect: type = protocol.SenseRequest) -> Envelope | None:
        """A query's payload, validated (None, and dropped, when it is not a valid ``expect``)."""
        payload = query.payload.to_bytes() if query.payload is not None else b""
        try:
            return protocol.decode(payload, self.run, None, self.limits, expect, nonce=self.nonce)
        except ProtocolError as e:
            self.drops.drop(str(query.key_expr), payload, e)
            return None

    def reply(self, query: zenoh.Query, msg: Any) -> None:
        try:
            query.reply(query.key_expr, self.rpc_encoder.encode(msg))
        except zenoh.ZError as e:
            log.debug("reply failed: %s", e)

    def query(self, key: str, msg: Any | None, expect: type, timeout: float = 2.0) -> Envelope | None:
        """One validated reply to a get, or None (no queryable yet, or only invalid replies)."""
        payload = self.rpc_encoder.encode(msg) if msg is not None else None
        for rep in self.session.get(key, payload=payload, timeout=timeout):
            if rep.ok is None:
                continue
            data = rep.ok.payload.to_bytes()
            self._received(len(data))
            try:
                return protocol.decode(data, self.run, str(rep.ok.key_expr), self.limits, expect, nonce=self.nonce)
            except ProtocolError as e:
                self.drops.drop(key, data, e)
        return None

    def close(self) -> None:
        self._closed = True
        for h in reversed(self._handles):
            try:
                h.undeclare()
            except Exception:  # already gone with the session
                pass
        self._handles.clear()
        try:
            self.session.close()
        except Exception as e:
            log.debug("session close: %s", e)
