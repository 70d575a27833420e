"""Beliefs made by hand for planner tests."""

from swarm.core.belief import Belief


def belief(shape: tuple[int, int], unsearched: list[tuple[slice, slice]] = (),
           walls: list[tuple[int, int]] = ()) -> Belief:
    """A belief where everything is searched free except the given unsearched blocks and walls."""
    b = Belief.empty(shape)
    b.searched[:] = True
    for rs, cs in unsearched:
        b.searched[rs, cs] = False
    for cell in walls:
        b.obstacle[cell] = True
    return b
