"""`swarm launch` prints the same summary line as `swarm sim`: free coverage beside total."""

from __future__ import annotations

from tests.tools.commands.test_sim import LINE, walled_map


def test_launch_summary_line_gives_free_coverage(swarm_runner, tmp_path):
    map_path = walled_map(tmp_path)
    code, stdout, stderr, doc = swarm_runner.launch("--map", str(map_path), "--robots", "2", "--steps", "8",
                                                    "--no-record")
    assert code == 0, stderr[-2000:]
    line = next(s for s in stdout.splitlines() if " robots, " in s)
    total, free = map(float, LINE.search(line).groups())
    assert total == round(100 * doc["coverage"][-1], 2)
    assert (total, free) == (59.72, 65.45)  # as `swarm sim --steps 8` on this map
