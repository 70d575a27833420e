"""swarm.core.routing's map and plan bookkeeping (the compiled kernels it calls: test_route_kernels.py)."""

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


def test_passable_is_the_8_connected_component_of_the_starts():
    obstacles = np.zeros((5, 7), bool)
    obstacles[:, 3] = True  # a wall splits the map
    obstacles[2, 3] = False  # ... with a one-cell door
    geo = Geometry(obstacles, np.array([[0, 0]]))
    assert geo.passable.sum() == (~obstacles).sum()
    obstacles[2, 3] = True
    geo = Geometry(obstacles, np.array([[0, 0]]))
    assert geo.passable.sum() == 15 and not geo.passable[geo.flat((0, 4))]


def test_geometry_is_the_padded_grid_with_what_is_left_to_cover():
    """Geometry is swarm.core.grid's padded map: the same indices, its passable cells the reachable
    ones, and the cells to cover those a reachable cell senses, less the searched ones."""
    from swarm.core.geometry import dilate
    from swarm.core.grid import PaddedGrid

    obstacles = np.zeros((6, 7), bool)
    obstacles[:, 3] = True  # a wall splits the map: the east half is out of reach
    searched = np.zeros((6, 7), bool)
    searched[0, :2] = True
    geo = Geometry(obstacles, np.array([[2, 1]]), searched)
    assert isinstance(geo, PaddedGrid) and geo.cell(geo.flat((4, 5))) == (4, 5)
    west = np.zeros_like(obstacles)
    west[:, :3] = True
    np.testing.assert_array_equal(geo.unpad(geo.passable), west)
    np.testing.assert_array_equal(geo.unpad(geo.need), dilate(west) & ~searched)
    assert geo.row[geo.flat((4, 5))] == 4 and geo.col[geo.flat((4, 5))] == 5
