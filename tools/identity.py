"""Behaviour identity: the paths of a fixed set of runs, hashed, against the hashes on file.

A refactor must not change a single decision. ``python -m tools.identity`` runs every algorithm on
several maps, sizes and seeds (binswarm's budget mode and the oracle included) with ``swarm sim``'s
code and compares a SHA-256 of each run's paths and coverage with ``tools/identity.json``;
``--write`` records the current hashes instead (only when a change is meant to alter behaviour).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from swarm.planners import PlannerConfig
from swarm.sim import simulate
from world.scenario import build_scenario

HASHES = Path(__file__).with_name("identity.json")
MAPS = Path(__file__).resolve().parents[1].parent / "shared" / "maps"


@dataclass(frozen=True)
class Case:
    """One run: ``swarm sim --map MAP --robots N --steps K --seed S --algorithm ALG``."""

    algorithm: str
    map: str
    robots: int
    seed: int
    steps: int | None = None

    @property
    def name(self) -> str:
        return f"{self.algorithm}|{self.map}|{self.robots}|{self.seed}|{self.steps}"


ALGORITHMS = ("proposed", "bin", "dmpc", "arpso", "frontier", "random", "binswarm", "oracle")
SETTINGS = (("random:20x20:seed=1", 4, 0, None), ("random:20x20:seed=7", 2, 3, None),
            ("random:40x20:seed=2", 4, 5, None), ("random:40x40:seed=3", 6, 1, 60),
            ("random:60x60:seed=4", 8, 2, 40), ("room-32-32-4.map", 5, 4, 50))


def cases() -> list[Case]:
    return [Case(a, m, n, s, k) for a in ALGORITHMS for (m, n, s, k) in SETTINGS]


def map_spec(name: str) -> str | None:
    """A generated map's name as it is; a benchmark map's path, or None where it is absent."""
    if name.startswith("random:"):
        return name
    path = MAPS / name
    return str(path) if path.exists() else None


def digest(case: Case) -> str | None:
    """SHA-256 of the run's paths and coverage curve; None when its map is not here."""
    spec = map_spec(case.map)
    if spec is None:
        return None
    scenario = build_scenario(spec, robots=case.robots, steps=case.steps, seed=case.seed)
    result = simulate(scenario, case.algorithm, PlannerConfig()).result
    text = json.dumps({"paths": result.paths, "coverage": result.coverage}, sort_keys=True, default=list)
    return hashlib.sha256(text.encode()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.identity", description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="record the current hashes in tools/identity.json")
    ap.add_argument("--only", default="", help="comma-separated algorithms to check (default: all)")
    args = ap.parse_args(argv)
    wanted = set(filter(None, args.only.split(",")))
    known = json.loads(HASHES.read_text()) if HASHES.exists() else {}
    found: dict[str, str] = {}
    differ = 0
    for case in cases():
        if wanted and case.algorithm not in wanted:
            continue
        got = digest(case)
        if got is None:
            print(f"skipped  {case.name} (map not found)")
            continue
        found[case.name] = got
        same = known.get(case.name) == got
        differ += not same
        print(f"{'same' if same else 'DIFFERS'}  {case.name}", flush=True)
    if args.write:
        HASHES.write_text(json.dumps({**known, **found}, indent=1, sort_keys=True) + "\n")
        print(f"wrote {len(found)} hashes to {HASHES}")
        return 0
    print(f"{len(found) - differ} of {len(found)} runs identical")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
