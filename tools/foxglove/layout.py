"""The Foxglove layout shipped beside this module (layout.json): what opening the app with it
shows -- the 3D panel (map, coverage, robots, routes), a coverage plot and the event log -- and
so which channels the app subscribes to."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

LAYOUT = Path(__file__).with_name("layout.json")


def load() -> dict[str, Any]:
    return json.loads(LAYOUT.read_text())


def topics(layout: dict[str, Any] | None = None) -> set[str]:
    """The topics the layout's panels draw: visible 3D topics, plotted message paths, the log's."""
    layout = layout or load()
    out: set[str] = set()
    for pid, cfg in layout["configById"].items():
        kind = pid.split("!")[0]
        if kind == "3D":
            out |= {t for t, c in cfg.get("topics", {}).items() if c.get("visible", True)}
        elif kind == "Plot":
            out |= {p["value"].split(".")[0] for p in cfg.get("paths", []) if p.get("enabled", True)}
        elif kind == "RosOut":
            out.add(cfg["topicToRender"])
    return out
