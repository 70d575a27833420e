"""The rows of the paper's tables (tools/bench/rows.py)."""

from __future__ import annotations

import argparse

import pytest

from tools.bench.options import BenchError
from tools.bench.rows import resolve_rows, select_rows, table_rows, twin_groups


def test_rows_of_the_tables():
    t3 = table_rows(3)
    assert [(r.size, r.steps, r.robots, r.targets) for r in t3] == [("20x20", 45, n, 60) for n in (2, 3, 4, 5)]
    t4 = table_rows(4)
    assert [(r.width, r.height, r.steps, r.robots, r.targets) for r in t4] == [
        (20, 20, 45, 4, 50), (40, 20, 90, 4, 50), (40, 30, 135, 4, 50), (40, 40, 180, 4, 50)]
    assert t4[1].map_spec(7) == "random:40x20:seed=1007"
    assert [r.row_id for r in select_rows([3, 4], ["3:4", "4:40x20"])] == ["3:4", "4:40x20"]
    with pytest.raises(BenchError):
        select_rows([3], ["4:40x20"])


def test_twins_are_the_rows_that_differ_only_in_targets():
    row3 = next(r for r in table_rows(3) if r.robots == 4)
    row4 = next(r for r in table_rows(4) if r.size == "20x20")
    assert [(r.row_id, [t.row_id for t in tw]) for r, tw in twin_groups([row3, row4])] == [("3:4", ["4:20x20"])]


def test_resolve_rows_reads_tables_and_rows():
    tables, rows = resolve_rows(argparse.Namespace(tables="4,3,4", rows="4:40x40, 3:2"))
    assert tables == [3, 4] and [r.row_id for r in rows] == ["3:2", "4:40x40"]
    for bad in ({"tables": "5", "rows": None}, {"tables": "x", "rows": None}, {"tables": "3", "rows": "3:9"}):
        with pytest.raises(BenchError):
            resolve_rows(argparse.Namespace(**bad))
