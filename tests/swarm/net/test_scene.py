"""The scene the live view and the export draw: what it keeps adds up to the run (coverage and BIN
as the core computes them from the paths), whatever the paths."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core.bin import BinParams
from swarm.core.metrics import free_coverage_curve, reachable_from, searched_after
from swarm.net import protocol as P
from swarm.net.scene import TOPIC_BIN, TOPIC_COVERAGE, TOPIC_ROBOTS, TOPIC_STATS, Scene
from swarm.planners.config import PlannerConfig
from swarm.sim import bin_snapshots_from_paths
from tests.tools.foxglove.decode import decode_grid
from tests.tools.test_export import out_dict


@st.composite
def walks(draw):
    """A small map and robots walking on its free cells (steps of at most one cell)."""
    h, w = draw(st.integers(3, 8)), draw(st.integers(3, 8))
    obstacles = np.array(draw(st.lists(st.booleans(), min_size=h * w, max_size=h * w)), bool).reshape(h, w)
    free = [tuple(c) for c in np.argwhere(~obstacles)]
    if not free:
        obstacles[0, 0] = False
        free = [(0, 0)]
    n, steps = draw(st.integers(1, 3)), draw(st.integers(0, 6))
    paths = []
    for _ in range(n):
        here = draw(st.sampled_from(free))
        path = [here]
        for _ in range(steps):
            options = [(r, c) for r, c in free if max(abs(r - here[0]), abs(c - here[1])) <= 1]
            here = draw(st.sampled_from(options))
            path.append(here)
        paths.append(path)
    return obstacles, paths


@settings(max_examples=40, deadline=None)
@given(walks())
def test_coverage_and_bin_are_the_core_s_from_the_paths(walk):
    obstacles, paths = walk
    steps = len(paths[0]) - 1
    scene = Scene(obstacles, BinParams())
    first = searched_after(paths, obstacles.shape, steps)
    want = bin_snapshots_from_paths(obstacles, [np.asarray(p) for p in paths], PlannerConfig(), range(steps + 1))
    for k in range(steps + 1):
        outs = {o.topic: out_dict(o) for o in scene.on_step(k, P.StepMsg(k, [p[k] for p in paths],
                                                                          [True] * len(paths), 0.0))}
        assert np.array_equal(decode_grid(outs[TOPIC_COVERAGE], "searched").astype(bool), (first >= 0) & (first <= k))
        assert np.array_equal(decode_grid(outs[TOPIC_BIN], "activity"), want[k].astype(np.float32))
        reach = reachable_from(obstacles, [p[0] for p in paths])  # SPEC's free coverage: these maps have pockets
        free = free_coverage_curve(paths, obstacles, steps, reach)[k]
        assert outs[TOPIC_STATS]["free_coverage"] == pytest.approx(100 * free, abs=1e-3)
        robots = {e["id"] for e in outs[TOPIC_ROBOTS]["entities"]}
        assert {f"robot/{i}" for i in range(len(paths))} <= robots


def test_old_steps_and_moves_of_other_steps_are_not_drawn():
    scene = Scene(np.zeros((3, 3), bool), BinParams())
    assert scene.on_step(1, P.StepMsg(1, [(0, 0)], [True], 0.0))
    assert scene.on_step(2, P.StepMsg(1, [(1, 1)], [True], 0.0)) == []  # a repeat (a restarted world)
    assert scene.on_step(3, P.StepMsg(2, [(1, 1), (2, 2)], [True, True], 0.0)) == []  # another swarm's size
    assert scene.on_move(4, P.MoveMsg(0, 0, (0, 1), [(0, 1)])) == []  # of an earlier step
    assert scene.on_move(5, P.MoveMsg(0, 1, (0, 1), [(0, 1)]))


def test_a_departure_is_a_warning_only_before_the_end():
    scene = Scene(np.zeros((3, 3), bool), BinParams())

    def left(role: str) -> dict:
        (out,) = scene.on_presence(2, role, False)
        return out_dict(out)

    scene.on_step(1, P.StepMsg(0, [(0, 0)], [True], 0.0))
    early = left("robot0")
    assert early["level"] == 3 and "left at step 0, before the run ended" in early["message"]
    assert left("recorder")["level"] == 2  # restarted, not lost
    scene.on_step(3, P.StepMsg(1, [(0, 0)], [True], 0.0, final=True))
    assert left("robot0") == {**left("robot0"), "level": 2, "message": "robot0 left"}


def test_a_frame_rate_draws_fewer_steps_and_loses_no_trail():
    """At most one drawn step per ``min_frame_ns``: the steps between still count (coverage,
    trails), a step with a death and every keyframe are drawn, and the next drawn step carries
    every trail cell not drawn yet."""
    scene = Scene(np.zeros((4, 4), bool), BinParams(), min_frame_ns=100)
    held: dict[str, dict] = {}
    drawn = []
    path = [(0, 0), (0, 1), (0, 2), (0, 3), (1, 3), (2, 3), (3, 3), (3, 2), (3, 1), (3, 0), (2, 0), (2, 1), (1, 1)]
    for k, cell in enumerate(path):
        alive = k < len(path) - 1  # dies at the last step
        outs = [o for o in scene.on_step(40 * k, P.StepMsg(k, [cell, (2, 2)], [True, alive], 0.0)) if o.topic == TOPIC_ROBOTS]
        if outs:
            drawn.append(k)
            held.update({e["id"]: e for e in out_dict(outs[0])["entities"]})
        assert scene.framed == bool(outs)
        assert bool(scene.on_move(40 * k + 1, P.MoveMsg(0, k, cell, [cell]))) == bool(outs)
    assert drawn == [0, 3, 6, 9, 12]  # every 100 ns of 40 ns steps, and the death
    from tests.tools.test_export import trail_points
    from swarm.net.scene import cell_xy
    assert trail_points(held, 0) == [cell_xy(c, 4) for c in path]
