"""`swarm robot`: check the options, then run one robot process until the run ends."""

from __future__ import annotations

import argparse
import sys

from swarm.net import robot
from swarm.net.commands import check_run_id, credentials_for, endpoints
from swarm.planners.config import OptionError


def run(args: argparse.Namespace) -> int:
    if args.id < 0:
        raise OptionError(f"--id must be >= 0, got {args.id}")
    if not 0 <= args.drop_token <= 1 or args.delay_token < 0:
        raise OptionError("--drop-token must be in [0, 1] and --delay-token >= 0")
    try:
        connect = endpoints(args.connect, "--connect")
        creds = credentials_for(args.credentials, f"robot{args.id}", connect, check=False)
        return robot.main(connect, check_run_id(args.run), args.id, args.timeout,
                          robot.Faults(args.drop_token, args.delay_token), creds)
    except robot.RobotError as e:
        print(f"swarm robot: {e}", file=sys.stderr)
        return 1
