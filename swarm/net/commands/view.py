"""`swarm view`: the live viewer process, serving a run to Foxglove over WebSocket."""

from __future__ import annotations

import argparse

from swarm.net import viewer
from swarm.net.commands import check_fps, check_run_id, credentials_for, endpoints, foxglove_address


def run(args: argparse.Namespace) -> int:
    host, port = foxglove_address(args.foxglove)
    return viewer.main(endpoints(args.connect, "--connect"), check_run_id(args.run), host, port, args.meta, args.map,
                       credentials_for(args.credentials, "viewer", args.connect), check_fps(args.fps))
