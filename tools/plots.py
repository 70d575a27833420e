"""Figures: the paper's Fig. 5 (BIN activity and trajectories) for one run, and the map pieces
`swarm analyse --plots` reuses.

matplotlib is imported lazily with the Agg backend so that headless machines and worker
processes never need a display. Figures use matplotlib's constrained layout, which makes room
for legends placed outside the axes, so nothing is cut off at the figure's edge.

Which targets count as found and which cells were sensed comes from the core
(:func:`swarm.core.metrics.searched_after`), so a figure and the run's Suc and coverage agree.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.metrics import found_mask, searched_after

#: Robot entries per column of a robot legend: more robots get more columns, not a taller legend.
LEGEND_ROWS = 16
#: Characters per line of a figure's title (a run summary is longer than a figure is wide).
TITLE_WIDTH = 100
HIDDEN_COLOUR = "0.62"  # obstacle cells no window has covered (not a viridis colour)
HIDDEN_HATCH = "////"
FOUND_STYLE = {"marker": "*", "color": "limegreen", "markeredgecolor": "k", "markeredgewidth": 0.6}
MISSED_STYLE = {"marker": "X", "color": "red", "markeredgecolor": "k", "markeredgewidth": 0.5}


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure(figsize: tuple[float, float], rows: int = 1, cols: int = 1) -> tuple[Any, Any]:
    """A figure whose layout keeps legends and colorbars outside the axes inside the figure."""
    return pyplot().subplots(rows, cols, figsize=figsize, layout="constrained", squeeze=False)


def settle(fig: Any) -> None:
    """Run the layout once without rendering: with square cells (fixed-aspect axes) and legends
    below them, constrained layout needs a second pass to keep every legend inside the figure."""
    fig.draw_without_rendering()


def save(fig: Any, out: str | Path, dpi: int = 110) -> Path:
    """Write ``fig`` (parent folders made) and free it; the tight bounding box is a second guard
    against anything drawn outside the figure."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    settle(fig)
    fig.savefig(out, dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    return out


def robot_colour(i: int, n: int) -> Any:
    """Robot i's colour, distinct for every robot of the run (tab10 repeats after ten)."""
    plt = pyplot()
    if n <= 10:
        return plt.get_cmap("tab10")(i)
    if n <= 20:
        return plt.get_cmap("tab20")(i)
    return plt.get_cmap("turbo")(i / max(n - 1, 1))


def integer_ticks(axis: Any) -> None:
    """Whole numbers only on ``axis`` (cells, steps): no 2.5."""
    from matplotlib.ticker import MaxNLocator

    axis.set_major_locator(MaxNLocator(integer=True))


def cell_axes(ax: Any, shape: tuple[int, int]) -> None:
    """Rows and columns are whole cells: integer ticks, "row"/"col" labels, row 0 at the top."""
    h, w = shape
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    integer_ticks(ax.xaxis)
    integer_ticks(ax.yaxis)
    ax.set_xlabel("col")
    ax.set_ylabel("row")


def unsensed_obstacles(obstacles: np.ndarray, paths: list[np.ndarray], upto: int) -> np.ndarray:
    """Obstacle cells no window covered by step ``upto``: the BIN holds them as unsearched, so
    on a heatmap they look like free space still to search unless drawn apart."""
    obs = np.asarray(obstacles, dtype=bool)
    return obs & (searched_after(paths, obs.shape, upto) < 0)


def _marker_size(shape: tuple[int, int], largest: float = 8.0, least: float = 5.0) -> float:
    """Marker size in points: about a cell on small maps, still visible on large ones."""
    return float(np.clip(largest * 20 / max(shape), least, largest))


def draw_targets(ax: Any, paths: list[np.ndarray], targets: np.ndarray | None, shape: tuple[int, int],
                 upto: int) -> None:
    """Targets found by step ``upto`` (green stars) and the rest (red crosses), counts in the labels."""
    if targets is None or not len(targets):
        return
    t = np.asarray(targets, dtype=np.int64).reshape(-1, 2)
    found = found_mask(paths, t, shape, upto)
    size = _marker_size(shape)
    for mask, style, name in ((found, FOUND_STYLE, "found"), (~found, MISSED_STYLE, "missed")):
        ax.plot(t[mask, 1], t[mask, 0], linestyle="none", markersize=size * (1.25 if name == "found" else 0.9),
                zorder=3, label=f"targets {name} ({int(mask.sum())}/{len(t)})", **style)


def draw_trajectories(ax: Any, obstacles: np.ndarray, paths: list[np.ndarray], upto: int,
                      targets: np.ndarray | None = None, title: str = "") -> None:
    """Map (obstacles dark), targets found and missed by step ``upto``, each robot's path up to
    ``upto``: start a circle, end a square; a legend below the map says which is which."""
    shape = obstacles.shape
    h, w = shape
    ax.imshow(obstacles, cmap="Greys", vmin=0, vmax=1.4, origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    draw_targets(ax, paths, targets, shape, upto)
    size = _marker_size(shape, 7.0, 4.5)
    for i, path in enumerate(paths):
        p = path[: upto + 1]
        if not len(p):
            continue
        colour = robot_colour(i, len(paths))
        ax.plot(p[:, 1], p[:, 0], "-", color=colour, linewidth=1.6 if max(shape) <= 40 else 1.1, zorder=2,
                label=f"robot {i}")
        ax.plot(p[0, 1], p[0, 0], "o", color=colour, markersize=size, markeredgecolor="k", zorder=4)
        ax.plot(p[-1, 1], p[-1, 0], "s", color=colour, markersize=size * 0.85, markeredgecolor="k", zorder=4)
    cell_axes(ax, shape)
    ax.set_title(title)
    marker_legend(ax, upto)


def marker_legend(ax: Any, upto: int) -> Any:
    """Below the map: start and end markers, targets found and missed (with this panel's counts)."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], marker="o", color="0.6", markeredgecolor="k", linestyle="none", label="start (step 0)"),
               Line2D([], [], marker="s", color="0.6", markeredgecolor="k", linestyle="none", label=f"end (step {upto})")]
    handles += [h for h in ax.get_lines() if h.get_label().startswith("targets ")]
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8,
                     frameon=False)


def robot_legend(ax: Any) -> Any:
    """The robots' colours, right of ``ax`` (once per figure; ``ax``'s other legend is kept); many
    robots make more columns rather than a legend taller than the figure."""
    handles = [h for h in ax.get_lines() if h.get_label().startswith("robot ")]
    kept = ax.get_legend()
    if kept is not None:
        ax.add_artist(kept)
        kept.set_clip_on(False)  # add_artist clips it to the axes, which drops it from the layout
    return ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, title="robots",
                     ncol=max(1, math.ceil(len(handles) / LEGEND_ROWS)))


def draw_activity(fig: Any, ax: Any, Q: np.ndarray, title: str, vmin: float = -0.5, vmax: float = 0.4,
                  hidden: np.ndarray | None = None, legend: bool = True) -> None:
    """A BIN activity heatmap on the fixed scale [-D, B] (the default BIN), so figures compare;
    ``hidden`` obstacle cells (never sensed) are hatched grey, apart from free cells to search
    (named in a legend unless the caller draws its own)."""
    h, w = Q.shape
    im = ax.imshow(Q, cmap="viridis", vmin=vmin, vmax=vmax, origin="upper")
    cax = ax.inset_axes((1.04, 0.0, 0.045, 1.0))  # exactly as tall as the map
    fig.colorbar(im, cax=cax, label=f"BIN activity Q  ({vmin:g} = sensed obstacle)")
    cell_axes(ax, (h, w))
    ax.set_title(title)
    if hidden is not None and hidden.any():
        from matplotlib.colors import ListedColormap

        edges_c, edges_r = np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5
        ax.pcolor(edges_c, edges_r, np.ma.masked_where(~hidden, np.ones(Q.shape)), cmap=ListedColormap([HIDDEN_COLOUR]),
                  hatch=HIDDEN_HATCH, edgecolor="0.35", linewidth=0, zorder=2)
    if legend:
        activity_legend(ax, hidden)


def activity_legend(ax: Any, hidden: np.ndarray | None, extra: list[Any] | None = None) -> Any | None:
    """Below a heatmap: what the hatched grey cells are (and ``extra`` handles, e.g. robots)."""
    from matplotlib.patches import Patch

    handles = list(extra or [])
    if hidden is not None and hidden.any():
        handles.insert(0, Patch(facecolor=HIDDEN_COLOUR, edgecolor="0.35", hatch=HIDDEN_HATCH,
                                label=f"obstacle, never sensed ({int(hidden.sum())} cells)"))
    if not handles:
        return None
    return ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, frameon=False,
                     ncol=min(5, len(handles)))


def fig5_figure(obstacles: np.ndarray, paths: list[np.ndarray], snapshots: dict[int, np.ndarray],
                targets: np.ndarray | None = None, title: str = "") -> Any:
    """Fig. 5 as a figure: activity (from ``snapshots``, step -> Q) and trajectories at step 10
    (or the end, if sooner) and at the end."""
    final = len(paths[0]) - 1 if paths else 0
    early = min(10, final)
    fig, axes = figure((11.5, 11), 2, 2)
    for col, k in enumerate((early, final)):
        Q = snapshots.get(k)
        if Q is not None:
            draw_activity(fig, axes[0, col], Q, f"neuron activity (step {k})",
                          hidden=unsensed_obstacles(obstacles, paths, k))
        else:
            axes[0, col].set_axis_off()
        draw_trajectories(axes[1, col], obstacles, paths, k, targets, f"trajectories (step {k})")
    robot_legend(axes[1, 1])
    if title:
        fig.suptitle(textwrap.fill(title, TITLE_WIDTH), fontsize=11)
    return fig


def plot_fig5(obstacles: np.ndarray, paths: list[np.ndarray], snapshots: dict[int, np.ndarray],
              out: str | Path, targets: np.ndarray | None = None, title: str = "") -> Path:
    """Fig. 5 written to ``out`` (see :func:`fig5_figure`); returns the file written."""
    return save(fig5_figure(obstacles, paths, snapshots, targets, title), out)
