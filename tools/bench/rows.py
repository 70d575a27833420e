"""The rows of the paper's Tables III and IV, and the trials' maps: what ``--tables``/``--rows`` select.

Trial ``i`` of a row runs on ``random:WxH:seed={MAP_SEED_BASE + i}``; rows with the same maps,
robots and steps (differing only in their targets) are twins and share their runs.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import Sequence

from tools.bench.options import BenchError, int_list
from tools.paper import TABLE3, TABLE3_SETUP, TABLE4, TABLE4_SETUP

MAP_SEED_BASE = 1000  # trial i runs on random:WxH:seed={MAP_SEED_BASE + i}


@dataclass(frozen=True)
class Row:
    """One row of Table III or IV: the setting every trial and algorithm of the row shares."""

    table: int
    width: int
    height: int
    steps: int
    robots: int
    targets: int

    @property
    def size(self) -> str:
        return f"{self.width}x{self.height}"

    @property
    def key(self) -> int | tuple[int, int]:
        """The paper's row key: N for Table III, (W, H) for Table IV."""
        return self.robots if self.table == 3 else (self.width, self.height)

    @property
    def label(self) -> str:
        return f"N={self.robots}" if self.table == 3 else self.size

    @property
    def row_id(self) -> str:
        """What ``--rows`` matches: ``3:N`` for Table III, ``4:WxH`` for Table IV."""
        return f"3:{self.robots}" if self.table == 3 else f"4:{self.size}"

    def map_spec(self, trial: int) -> str:
        return f"random:{self.size}:seed={MAP_SEED_BASE + trial}"

    def cost(self) -> float:
        """Rough relative cost of one run, to submit the biggest tasks first."""
        return self.steps * self.robots * (1.0 + self.width * self.height / 400.0)


def table_rows(table: int) -> list[Row]:
    if table == 3:
        s = TABLE3_SETUP
        return [Row(3, s["width"], s["height"], s["steps"], n, s["targets"]) for n in TABLE3]
    if table == 4:
        s = TABLE4_SETUP
        return [Row(4, w, h, steps, s["robots"], s["targets"]) for (w, h), (steps, _) in TABLE4.items()]
    raise BenchError(f"--tables: unknown table {table}: choose 3 and/or 4")


def select_rows(tables: Sequence[int], rows: Sequence[str] | None = None) -> list[Row]:
    """The rows of the chosen tables, optionally restricted to ``rows`` ids (``3:4``, ``4:40x20``)."""
    out = [r for t in tables for r in table_rows(t)]
    if rows:
        known = {r.row_id: r for t in (3, 4) for r in table_rows(t)}
        for rid in rows:
            if rid not in known:
                raise BenchError(f"--rows: unknown row {rid!r}: choose from {', '.join(known)}")
        out = [r for r in out if r.row_id in set(rows)]
        if not out:
            raise BenchError(f"--rows {','.join(rows)} selects no row of --tables {','.join(map(str, tables))}")
    return out


def twin_groups(rows: Sequence[Row]) -> list[tuple[Row, list[Row]]]:
    """Rows grouped by what the simulation depends on (map size, steps, robots): (first, twins)."""
    groups: dict[tuple[int, int, int, int], list[Row]] = {}
    for r in rows:
        groups.setdefault((r.width, r.height, r.steps, r.robots), []).append(r)
    return [(g[0], g[1:]) for g in groups.values()]


def resolve_rows(args: argparse.Namespace) -> tuple[list[int], list[Row]]:
    """(the tables, their rows) that ``--tables`` and ``--rows`` select."""
    tables = sorted(set(int_list(args.tables, "--tables")))
    for t in tables:
        table_rows(t)  # validates
    rows_filter = [x for x in args.rows.replace(" ", "").split(",") if x] if args.rows else None
    return tables, select_rows(tables, rows_filter)
