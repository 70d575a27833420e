"""`swarm router`: a relay router for the robots of one host of a multi-host swarm."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading

from swarm.net.acl import access_control
from swarm.net.commands import check_run_id, credentials_for, endpoints
from swarm.net.transport import ConnectError, open_session
from swarm.planners.config import OptionError

log = logging.getLogger(__name__)


def run(args: argparse.Namespace) -> int:
    listen = endpoints([args.listen], "--listen")
    connect = endpoints(args.connect, "--connect")
    run_id = args.run if args.run == "*" else check_run_id(args.run)
    if not 1 <= args.robots <= 100_000:
        raise OptionError(f"--robots must be 1..100000, got {args.robots}")
    creds = credentials_for(args.credentials, "router", listen + connect)
    if creds is None:
        raise OptionError("swarm router needs tls/ endpoints and --credentials DIR")
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = open_session("router", listen=listen, connect=connect, creds=creds,
                               acl=access_control(run_id, args.robots, upstream="supervisor"))
    except ConnectError as e:
        print(f"swarm router: {e}", file=sys.stderr)
        return 1
    log.warning("relaying %s for robots 0..%d to %s", listen[0], args.robots - 1, ", ".join(connect))
    try:
        stop.wait()
    finally:
        session.close()
    return 0
