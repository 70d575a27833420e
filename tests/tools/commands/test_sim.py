"""`swarm sim`'s summary line: coverage of all cells and of the reachable free cells, on a map
where the two differ (a solid block no window reaches inside, and a sealed-off free pocket)."""

from __future__ import annotations

import json
import re

from swarm.cli import main
from swarm.core import metrics as M
from world.maps import load_map

MAP = """type octile
height 12
width 12
map
............
............
............
...@@@@@....
...@@@@@....
...@@@@@....
...@@@@@....
...@@@@@....
............
.........@@@
.........@.@
.........@@@
"""

LINE = re.compile(r"coverage (\d+\.\d\d) % of all cells, (\d+\.\d\d) % of reachable free cells, targets \d+/\d+$")


def walled_map(tmp_path):
    path = tmp_path / "walled.map"
    path.write_text(MAP)
    return path


def test_the_map_has_a_pocket_no_robot_reaches(tmp_path):
    obstacles = load_map(str(walled_map(tmp_path))).obstacles
    assert M.reachable_from(obstacles, [(0, 0)]).sum() == (~obstacles).sum() - 1  # the free cell at (10, 10)


def test_sim_summary_line_gives_free_coverage(tmp_path, capsys):
    map_path, out = walled_map(tmp_path), tmp_path / "run.json"
    assert main(["sim", "--map", str(map_path), "--robots", "2", "--steps", "12", "--no-files",
                 "--json", str(out)]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    doc = json.loads(out.read_text())
    total, free = map(float, LINE.search(line).groups())
    assert total == round(100 * doc["coverage"][-1], 2)
    assert (total, free) == (63.19, 66.36)  # the block's inside pulls total coverage down, not free coverage
    assert "free_coverage" not in doc  # the run result's format is unchanged
