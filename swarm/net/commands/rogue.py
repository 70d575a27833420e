"""`swarm rogue`: the hostile client of the fault-injection tests."""

from __future__ import annotations

import argparse

from swarm.net import rogue
from swarm.net.commands import check_run_id, credentials_for, endpoints


def run(args: argparse.Namespace) -> int:
    return rogue.main(endpoints(args.connect, "--connect"), check_run_id(args.run), args.key, args.from_step,
                      args.seconds, credentials_for(args.credentials, "rogue", args.connect), args.robots)
