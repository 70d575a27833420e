"""`swarm world`: read the run's description from --meta, then run the world process."""

from __future__ import annotations

import argparse
import json

from swarm.net import world as process
from swarm.net.commands import check_run_id, credentials_for, endpoints
from swarm.net.run_info import config_of, scenario_of
from swarm.planners.config import OptionError
from world.maps import MapError
from world.scenario import ScenarioError


def run(args: argparse.Namespace) -> int:
    try:
        meta = json.loads(args.meta)
        scenario, config = scenario_of(meta), config_of(meta)
    except (ValueError, ScenarioError, MapError) as e:
        raise OptionError(f"--meta: {e}") from None
    try:
        nonce = bytes.fromhex(meta["nonce"]) if meta.get("nonce") else None
    except ValueError:
        raise OptionError("--meta: nonce must be hex") from None
    return process.main(endpoints(args.connect, "--connect"), check_run_id(args.run), scenario, meta["algorithm"],
                        config, args.deadline, args.join_timeout, args.snapshot, args.resume,
                        credentials_for(args.credentials, "world", args.connect), nonce)
