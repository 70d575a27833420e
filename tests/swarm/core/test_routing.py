"""swarm.core.routing's plan bookkeeping (the compiled kernels it calls: test_route_kernels.py)."""

import numpy as np

from swarm.core.routing import Fields, Geometry, Plan


def test_arrivals_add_up_the_moves_along_each_route_around_walls():
    obstacles = np.zeros((5, 9), bool)
    obstacles[0:4, 4] = True  # a wall with its gap at the bottom row
    geo = Geometry(obstacles, np.array([(2, 0), (0, 8)]))
    routes = [[geo.flat((2, 3)), geo.flat((0, 6))], []]
    plan = Plan(geo, routes, Fields.of(geo, {v for r in routes for v in r}), True)
    # (2,0) -> (2,3): 3 moves; (2,3) -> (4,4) -> (0,6): 2 + 4 around the wall's end
    assert plan.arrivals == [[3, 9], []]
