"""`swarm recover`: rewrite a truncated recording into a finished, indexed one."""

from __future__ import annotations

import argparse

from swarm.planners.config import OptionError
from tools.recording import RecordingError
from tools.recover import recover


def run(args: argparse.Namespace) -> int:
    try:
        r = recover(args.file, args.out)
    except (RecordingError, ValueError) as e:
        raise OptionError(str(e)) from None
    state = "was truncated" if r.was_truncated else "was already finished"
    print(f"{args.out}: {r.messages} messages rewritten, indexed ({args.file} {state})")
    return 0
