"""tools/foxglove/layout.json: the app opened with it shows what the scene draws, nothing else."""

from __future__ import annotations

import numpy as np

from swarm.net import scene as S
from tests.tools.test_export import out_dict
from tools.foxglove import layout


def test_the_layout_draws_only_what_the_scene_sends():
    doc = layout.load()
    assert set(doc) >= {"configById", "layout", "globalVariables", "userNodes"}
    assert layout.topics() <= set(S.TOPICS)
    assert {"/map", "/robots", "/coverage", "/stats", "/events"} <= layout.topics()


def test_its_panels_name_real_fields():
    doc = layout.load()
    grid = np.zeros((2, 2), bool)
    made = {"/map": S.map_grid(0, grid), "/coverage": S.coverage_grid(0, grid), "/bin": S.activity_grid(0, grid, 0.0)}
    fields = {t: {f["name"] for f in out_dict(S.Out(t, 0, g))["fields"]} for t, g in made.items()}
    panels = doc["configById"]
    (three_d,) = [c for k, c in panels.items() if k.startswith("3D!")]
    assert three_d["followTf"] == S.FRAME
    for topic, cfg in three_d["topics"].items():
        if "colorField" in cfg:
            assert cfg["colorField"] in fields[topic], topic
        if cfg.get("colorMode") == "rgba-fields":
            assert {"red", "green", "blue", "alpha"} <= fields[topic], topic
    (plot,) = [c for k, c in panels.items() if k.startswith("Plot!")]
    for path in plot["paths"]:
        topic, field = path["value"].split(".")
        assert topic == S.TOPIC_STATS and field in S.STATS_SCHEMA["properties"]


def test_the_split_tree_names_every_panel_once():
    doc = layout.load()

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(doc["layout"])) == sorted(doc["configById"])
