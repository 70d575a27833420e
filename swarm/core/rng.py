"""Every random draw derives from (seed, step, robot, purpose) (docs/conventions.md#randomness).

A robot process can then reproduce its own draws alone, and the distributed swarm matches the
in-process run bit for bit: no stream is ever shared between robots. Each kind of draw has its
own :class:`Purpose`, so draws that decisions do not consume (starts, targets) never shift when
a planner changes.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np


class Purpose(IntEnum):
    ORDER = 1
    TIE = 2
    RANDOM_MOVE = 3
    PSO = 4
    FRONTIER = 5
    STARTS = 6
    TARGETS = 7
    PLANNER = 8
    FAULT = 9


def rng_for(seed: int, step: int, robot: int, purpose: Purpose) -> np.random.Generator:
    """A generator for one (seed, step, robot, purpose); robot = -1 for swarm-wide draws.

    seed must be >= 0; step and robot are shifted by one so that -1 is representable.
    """
    return np.random.default_rng([int(seed), int(step) + 1, int(robot) + 1, int(purpose)])
