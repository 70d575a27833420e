"""The binswarm plan a decision token carries (``token.extra["binswarm_plan"]``): when it was made,
each robot's viewpoints and when each is planned to be reached.

It lives apart from the planner (swarm.planners.binswarm) so that the readers of a token -- the
live viewer, the export -- can decode it without importing the route search and its compiled
kernels.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

PLAN_KEY = "binswarm_plan"  # token.extra: the plan made this step by the first robot of the order


@dataclass(frozen=True)
class RoutePlan:
    """What the token carries: when the plan was made, each robot's viewpoints (flat indices of
    the padded map) and the step each is planned to be reached."""

    step: int
    routes: tuple[tuple[int, ...], ...]
    eta: tuple[tuple[int, ...], ...]
    tight: bool = False  # made in budget mode (the routes would not all fit in the remaining budget)

    def to_msg(self) -> dict[str, Any]:
        return {"step": self.step, "routes": [list(r) for r in self.routes], "eta": [list(e) for e in self.eta],
                "tight": self.tight}

    @classmethod
    def from_msg(cls, msg: Any, robots: int, size: int) -> "RoutePlan | None":
        """The plan in a token, or None when it is missing or malformed (then it is ignored)."""
        try:
            step = int(msg["step"])
            routes = tuple(tuple(int(v) for v in r) for r in msg["routes"])
            eta = tuple(tuple(int(t) for t in e) for e in msg["eta"])
            tight = bool(msg.get("tight", False))
        except (KeyError, TypeError, ValueError, AttributeError):
            return None
        if len(routes) != robots or len(eta) != robots or any(len(r) != len(e) for r, e in zip(routes, eta)):
            return None
        if any(not 0 <= v < size for r in routes for v in r):
            return None
        return cls(step, routes, eta, tight)

    @classmethod
    def in_token(cls, extra: dict[str, Any], robots: int, shape: tuple[int, int]) -> "RoutePlan | None":
        """The plan a token's ``extra`` carries on a map of ``shape``, or None (none, or malformed)."""
        sent = extra.get(PLAN_KEY)
        return None if sent is None else cls.from_msg(sent, robots, (shape[0] + 2) * (shape[1] + 2))

    def route_cells(self, robot: int, width: int) -> list[tuple[int, int]]:
        """Robot ``robot``'s viewpoints as (row, col) cells of a map ``width`` wide: the routes hold
        flat indices of the map padded by a wall ring (:class:`swarm.core.routing.Geometry`), which is
        what the robots route on; readers of a recording want cells."""
        stride = width + 2
        return [(v // stride - 1, v % stride - 1) for v in self.routes[robot]]
