"""`swarm record`: the recorder process, writing a run's bus traffic to MCAP."""

from __future__ import annotations

import argparse

from swarm.net import recorder
from swarm.net.commands import check_run_id, credentials_for, endpoints


def run(args: argparse.Namespace) -> int:
    return recorder.main(endpoints(args.connect, "--connect"), check_run_id(args.run), args.out, args.meta, args.map,
                         credentials_for(args.credentials, "recorder", args.connect))
