"""`swarm recover`: rewrite a truncated recording into a finished, indexed one."""

from __future__ import annotations

import argparse

from swarm.planners.config import OptionError
from tools.recording import RecordingError, RunIndex, read_recording, run_state
from tools.recover import recover


def run(args: argparse.Namespace) -> int:
    try:
        r = recover(args.file, args.out)
    except (RecordingError, ValueError) as e:
        raise OptionError(str(e)) from None
    index = RunIndex.of(read_recording(args.out))
    finished = any(e.msg.final for e in index.events().values())
    before = run_state(r.was_truncated, finished)
    print(f"{args.out}: {r.messages} messages rewritten, indexed ({args.file} was {before}; the copy is "
          f"{run_state(False, finished)})")
    return 0
