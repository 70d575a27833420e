"""The run result's summary line: coverage of all cells beside free coverage, which is what can be
read on a map that is mostly walls; the JSON format stays `binswarm.run/1` as it was."""

from __future__ import annotations

import numpy as np

from swarm.core import metrics as M
from swarm.core.result import RunResult


def walled(path: list[tuple[int, int]]) -> tuple[RunResult, np.ndarray]:
    """A 5x5 map split by a wall down column 2; the robot starts left of it, so only the 10 cells
    left of the wall are reachable free cells."""
    obstacles = np.zeros((5, 5), dtype=bool)
    obstacles[:, 2] = True
    steps = len(path) - 1
    cov = [float(x) for x in M.coverage_curve([np.asarray(path)], obstacles.shape, steps)]
    return RunResult("test:walled", 5, 5, "random", 0, steps, [path], [(0, 0)], 1, cov), obstacles


def test_summary_gives_free_coverage_beside_total_coverage():
    result, obstacles = walled([(2, 0)])
    # the window of (2, 0): rows 1-3, cols 0-1: 6 of 25 cells, 6 of the 10 reachable free cells
    line = result.summary(obstacles)
    assert "coverage 24.00 % of all cells, 60.00 % of reachable free cells, targets 1/1" in line, line
    assert result.free_coverage(obstacles) == 0.6


def test_free_coverage_counts_sensed_walls_only_in_total_coverage():
    result, obstacles = walled([(2, 1), (3, 1), (4, 1)])
    # rows 1-4, cols 0-2: 12 cells, 4 of them wall; free coverage 8/10
    assert result.coverage[-1] == 12 / 25
    assert "48.00 % of all cells, 80.00 % of reachable free cells" in result.summary(obstacles)
    assert result.free_coverage(obstacles) == 0.8


def test_without_the_map_the_summary_says_which_coverage_it_is():
    result, _ = walled([(2, 0)])
    line = result.summary()
    assert "coverage 24.00 % of all cells, targets 1/1" in line and "free" not in line


def test_summary_leaves_the_json_format_unchanged():
    result, obstacles = walled([(2, 0), (3, 1)])
    before = result.to_json()
    result.summary(obstacles)
    assert result.to_json() == before
    assert set(before) == {"format", "map", "algorithm", "seed", "steps", "robots", "targets", "targets_found",
                           "coverage"}
