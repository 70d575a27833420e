"""`swarm launch` prints the same summary line as `swarm sim`: free coverage beside total."""

from __future__ import annotations

from tests.tools.commands.test_sim import LINE, free_coverage_of, walled_map


def test_launch_summary_line_gives_free_coverage(swarm_runner, tmp_path):
    map_path = walled_map(tmp_path)
    code, stdout, stderr, doc = swarm_runner.launch("--map", str(map_path), "--robots", "2", "--steps", "8",
                                                    "--no-record")
    assert code == 0, stderr[-2000:]
    line = next(s for s in stdout.splitlines() if " robots, " in s)
    total, free = map(float, LINE.search(line).groups())
    assert total == round(100 * doc["coverage"][-1], 2)
    assert free == round(100 * free_coverage_of(doc, map_path), 2)
