"""Fig. 5 (`tools.plots`): cell axes with integer ticks and labels, markers and targets explained,
found and missed targets told apart by the core's sensing rule, never-sensed obstacles drawn
apart from free cells still to search, and every legend inside the figure."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.core import metrics as M
from tools import plots

H, W = 20, 20  # a size whose default ticks are 0, 2.5, 5, ... (not cells)


@pytest.fixture(scope="module")
def scene():
    """A map with a solid 5x5 block (its top row sensed from step 6, the rest never), two robots,
    four targets: two found at step 0, one only after step 10, one never."""
    obstacles = np.zeros((H, W), dtype=bool)
    obstacles[3:8, 6:11] = True
    east = [(2, c) for c in range(1, 17)] + [(r, 16) for r in range(3, 13)]
    west = [(12, 1)] * len(east)  # stays: senses only its corner
    paths = [np.asarray(east, dtype=np.int64), np.asarray(west, dtype=np.int64)]
    targets = np.asarray([(2, 2), (2, 15), (12, 12), (11, 2)], dtype=np.int64)
    snapshots = {k: np.zeros((H, W)) for k in (10, len(east) - 1)}
    return obstacles, paths, targets, snapshots


@pytest.fixture
def fig5(scene):
    obstacles, paths, targets, snapshots = scene
    fig = plots.fig5_figure(obstacles, paths, snapshots, targets, "a title " * 30)
    fig.canvas.draw()
    yield fig
    plots.pyplot().close(fig)


def map_axes(fig):
    """The four panels (colorbars are inset axes of the heatmaps, not panels)."""
    return [ax for ax in fig.axes if ax.get_images()]


def legend_texts(ax) -> list[str]:
    return [t.get_text() for leg in ax.get_children() if type(leg).__name__ == "Legend" for t in leg.get_texts()]


def test_every_panel_has_integer_cell_ticks_and_row_col_labels(fig5):
    panels = map_axes(fig5)
    assert len(panels) == 4
    for ax in panels:
        for ticks, (lo, hi) in ((ax.get_xticks(), ax.get_xlim()), (ax.get_yticks(), sorted(ax.get_ylim()))):
            shown = [t for t in ticks if lo <= t <= hi]
            assert len(shown) >= 3 and all(float(t).is_integer() for t in shown), shown
        assert (ax.get_xlabel(), ax.get_ylabel()) == ("col", "row")


def test_markers_and_targets_are_explained_with_the_core_counts(scene, fig5):
    obstacles, paths, targets, _ = scene
    trajectories = [ax for ax in map_axes(fig5) if ax.get_title().startswith("trajectories")]
    assert [ax.get_title() for ax in trajectories] == ["trajectories (step 10)", f"trajectories (step {len(paths[0]) - 1})"]
    for ax, k in zip(trajectories, (10, len(paths[0]) - 1)):
        texts = legend_texts(ax)
        found = M.targets_found(paths, targets, obstacles.shape, k)
        assert "start (step 0)" in texts and f"end (step {k})" in texts, texts
        assert f"targets found ({found}/4)" in texts and f"targets missed ({4 - found}/4)" in texts, texts
    assert "targets found (2/4)" in legend_texts(trajectories[0])  # (2,15) is found after step 10
    assert "targets found (3/4)" in legend_texts(trajectories[1])
    assert {f"robot {i}" for i in range(2)} <= set(legend_texts(trajectories[1]))


def test_found_and_missed_targets_are_drawn_apart(scene, fig5):
    obstacles, paths, targets, _ = scene
    ax = [ax for ax in map_axes(fig5) if ax.get_title().startswith("trajectories")][-1]
    lines = {ln.get_label(): ln for ln in ax.get_lines() if ln.get_label().startswith("targets ")}
    found, missed = lines["targets found (3/4)"], lines["targets missed (1/4)"]
    assert found.get_marker() != missed.get_marker() and found.get_color() != missed.get_color()
    assert [tuple(map(int, xy)) for xy in zip(missed.get_ydata(), missed.get_xdata())] == [(12, 12)]
    assert M.found_mask(paths, targets, obstacles.shape, len(paths[0]) - 1).tolist() == \
        [tuple(t) != (12, 12) for t in targets]  # all but the missed one


def test_never_sensed_obstacles_are_hatched_and_named(scene, fig5):
    obstacles, paths, _, _ = scene
    heatmaps = [ax for ax in map_axes(fig5) if ax.get_title().startswith("neuron activity")]
    for ax, k in zip(heatmaps, (10, len(paths[0]) - 1)):
        hidden = obstacles & (M.searched_after(paths, obstacles.shape, k) < 0)
        assert 0 < hidden.sum() < obstacles.sum()  # the block's edge next to the path was sensed
        (mesh,) = [c for c in ax.collections if c.get_hatch() == plots.HIDDEN_HATCH]
        drawn = ~np.ma.getmaskarray(mesh.get_array()).reshape(obstacles.shape)
        assert (drawn == hidden).all()
        assert f"obstacle, never sensed ({int(hidden.sum())} cells)" in legend_texts(ax)
    assert np.array_equal(plots.unsensed_obstacles(obstacles, paths, 0), obstacles)  # no window reaches the block


def legends_of(fig):
    return [c for ax in fig.axes for c in ax.get_children() if type(c).__name__ == "Legend"] + list(fig.legends)


def assert_inside(fig) -> None:
    plots.settle(fig)  # as plots.save does before it writes the file
    fig.canvas.draw()
    box = fig.bbox
    for leg in legends_of(fig):
        e = leg.get_window_extent()
        assert box.x0 <= e.x0 and e.x1 <= box.x1 and box.y0 <= e.y0 and e.y1 <= box.y1, (e, box)


def test_legends_and_title_stay_inside_the_figure(fig5):
    assert len(legends_of(fig5)) == 5  # two heatmap notes, two marker legends, the robots
    assert_inside(fig5)
    title = fig5._suptitle
    assert "\n" in title.get_text()  # a long summary is wrapped
    e = title.get_window_extent()
    assert fig5.bbox.x0 <= e.x0 and e.x1 <= fig5.bbox.x1


def test_many_robots_get_distinct_colours_and_legend_columns(scene):
    obstacles, _, _, _ = scene
    free = np.argwhere(~obstacles)[:40]
    paths = [np.asarray([c, c], dtype=np.int64) for c in free]
    fig = plots.fig5_figure(obstacles, paths, {}, None)
    try:
        robots = [leg for leg in legends_of(fig) if leg.get_title().get_text() == "robots"]
        assert len(robots) == 1 and robots[0]._ncols == 3  # 40 robots, 16 a column
        assert_inside(fig)
    finally:
        plots.pyplot().close(fig)
    assert len({plots.robot_colour(i, 40) for i in range(40)}) == 40
    assert len({plots.robot_colour(i, 12) for i in range(12)}) == 12


def test_plot_fig5_writes_the_file(scene, tmp_path):
    obstacles, paths, targets, snapshots = scene
    out = plots.plot_fig5(obstacles, paths, snapshots, tmp_path / "deep" / "fig5.png", targets, "t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
