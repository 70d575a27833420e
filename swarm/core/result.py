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

from swarm.core.metrics import free_coverage_curve, reachable_from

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

    def free_coverage(self, obstacles: np.ndarray) -> float:
        """Searched free cells / free cells reachable from the starts, at the last step (SPEC's free
        coverage, as `swarm analyse` reports it). Needs the map: the result does not hold it."""
        paths = self.path_arrays()
        starts = [p[0] for p in paths if len(p)]
        reach = reachable_from(obstacles, starts)
        return float(free_coverage_curve(paths, obstacles, self.steps, reach)[-1])

    def summary(self, obstacles: np.ndarray | None = None) -> str:
        """One line for the terminal. Coverage of all cells (the paper's) alone cannot be read on a
        map that is half walls, so with the map's ``obstacles`` it also gives free coverage."""
        n = len(self.paths)
        found = f"{self.targets_found}/{len(self.targets)}"
        cov = f"coverage {100 * self.coverage[-1]:.2f} % of all cells"
        if obstacles is not None:
            cov += f", {100 * self.free_coverage(obstacles):.2f} % of reachable free cells"
        return (f"{self.algorithm}: {n} robots, {self.steps} steps on {self.map_source} "
                f"({self.width}x{self.height}), seed {self.seed}: {cov}, targets {found}")
