"""The run result (`binswarm.run/1`): what `sim` and `launch` write and `analyse` checks against.

Its fields and their meaning (``path[k]``, ``coverage[k]`` after step k, ``died_at``) are in
docs/conventions.md#run-result-json; outside checks read this file, so the format is fixed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

FORMAT = "binswarm.run/1"


@dataclass
class RunResult:
    """One run's outcome; :meth:`to_json` is the file, with ``extra`` keys merged in at the top."""

    map_source: str
    height: int
    width: int
    algorithm: str
    seed: int
    steps: int
    paths: list[list[tuple[int, int]]]
    targets: list[tuple[int, int]]
    targets_found: int
    coverage: list[float]
    died_at: dict[int, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        robots = []
        for i, path in enumerate(self.paths):
            entry: dict[str, Any] = {"id": i, "path": [[int(r), int(c)] for r, c in path]}
            if i in self.died_at:
                entry["died_at"] = int(self.died_at[i])
            robots.append(entry)
        out = {
            "format": FORMAT,
            "map": {"source": self.map_source, "height": self.height, "width": self.width},
            "algorithm": self.algorithm, "seed": self.seed, "steps": self.steps,
            "robots": robots,
            "targets": [[int(r), int(c)] for r, c in self.targets],
            "targets_found": int(self.targets_found),
            "coverage": [float(x) for x in self.coverage],
        }
        out.update(self.extra)
        return out

    def write(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_json(), indent=1) + "\n")

    def path_arrays(self) -> list[np.ndarray]:
        return [np.asarray(p, dtype=np.int64).reshape(-1, 2) for p in self.paths]

    def summary(self) -> str:
        n = len(self.paths)
        found = f"{self.targets_found}/{len(self.targets)}"
        return (f"{self.algorithm}: {n} robots, {self.steps} steps on {self.map_source} "
                f"({self.width}x{self.height}), seed {self.seed}: coverage {100 * self.coverage[-1]:.2f} %, "
                f"targets {found}")
