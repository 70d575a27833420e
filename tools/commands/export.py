"""`swarm export FILE --foxglove OUT.mcap`: the Foxglove view of a recording (tools.export)."""

from __future__ import annotations

import argparse

from swarm.planners.config import OptionError
from tools.commands import check_output
from tools.export import export_foxglove
from tools.recording import RecordingError


def run(args: argparse.Namespace) -> int:
    """`swarm export`: 0 on success; an unusable file is an OptionError (one line, exit 2)."""
    check_output(args.foxglove, "--foxglove", (".mcap",))
    try:
        summary = export_foxglove(args.file, args.foxglove)
    except RecordingError as e:
        raise OptionError(str(e)) from None
    except OSError as e:
        raise OptionError(f"{e.filename or args.foxglove}: {e.strerror or e}") from None
    print(summary.line())
    return 0
