"""Figures: the paper's Fig. 5 (BIN activity and trajectories) for one run.

matplotlib is imported lazily with the Agg backend so that headless machines and worker
processes never need a display.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend, imported on first use."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def draw_trajectories(ax: Any, obstacles: np.ndarray, paths: list[np.ndarray], upto: int,
                      targets: np.ndarray | None = None, title: str = "") -> None:
    """Map (obstacles dark, targets x), each robot's path up to step ``upto``: start a circle,
    end a square."""
    h, w = obstacles.shape
    ax.imshow(obstacles, cmap="Greys", vmin=0, vmax=1.4, origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5))
    colours = pyplot().get_cmap("tab10")
    if targets is not None and len(targets):
        ax.scatter(targets[:, 1], targets[:, 0], marker="x", s=12, c="0.45", linewidths=0.8, label="targets")
    for i, path in enumerate(paths):
        p = path[: upto + 1]
        colour = colours(i % 10)
        ax.plot(p[:, 1], p[:, 0], "-", color=colour, linewidth=1.6, label=f"robot {i}")
        ax.plot(p[0, 1], p[0, 0], "o", color=colour, markersize=6)
        ax.plot(p[-1, 1], p[-1, 0], "s", color=colour, markersize=5, markeredgecolor="k")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_title(title)
    ax.set_xlabel("col")
    ax.set_ylabel("row")


def draw_activity(fig: Any, ax: Any, Q: np.ndarray, title: str, vmin: float = -0.5, vmax: float = 0.4) -> None:
    """A BIN activity heatmap on the fixed scale [-D, B] (the default BIN), so figures compare."""
    im = ax.imshow(Q, cmap="viridis", vmin=vmin, vmax=vmax, origin="upper")
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="activity Q")
    ax.set_title(title)


def plot_fig5(obstacles: np.ndarray, paths: list[np.ndarray], snapshots: dict[int, np.ndarray],
              out: str | Path, targets: np.ndarray | None = None, title: str = "") -> Path:
    """Fig. 5: activity (from ``snapshots``, step -> Q) and trajectories at step 10 (or the end,
    if sooner) and at the end; returns the file written."""
    plt = pyplot()
    final = len(paths[0]) - 1 if paths else 0
    early = min(10, final)
    fig, axes = plt.subplots(2, 2, figsize=(10, 9.5))
    for col, k in enumerate((early, final)):
        Q = snapshots.get(k)
        if Q is not None:
            draw_activity(fig, axes[0, col], Q, f"neuron activity (step {k})")
        else:
            axes[0, col].set_axis_off()
        draw_trajectories(axes[1, col], obstacles, paths, k, targets, f"trajectories (step {k})")
    axes[1, 1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
