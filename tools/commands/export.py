"""`swarm export FILE --foxglove OUT.mcap`: the Foxglove view of a recording (tools.export)."""

from __future__ import annotations

import argparse
import sys

from tools.commands import check_output
from tools.export import export_foxglove
from tools.recording import RecordingError


def run(args: argparse.Namespace) -> int:
    """`swarm export`: 0 on success; a one-line error on stderr and 2 for an unusable file."""
    check_output(args.foxglove, "--foxglove", (".mcap",))
    try:
        summary = export_foxglove(args.file, args.foxglove)
    except RecordingError as e:
        print(f"swarm export: error: {str(e).splitlines()[0] if str(e) else 'unreadable recording'}",
              file=sys.stderr)
        return 2
    except OSError as e:
        print(f"swarm export: error: {e.filename or args.foxglove}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(summary.line())
    return 0
