"""`swarm bench`: the paper's tables and the project's measurements, one module per mode.

swarm/cli.py builds the `bench` sub-parser with :func:`add_arguments` and runs :func:`run`
(tools/bench/cli.py); the modes are tables.py, timing.py, swarm.py, faults.py and sight.py.
"""

from tools.bench.cli import add_arguments, run

__all__ = ["add_arguments", "run"]
