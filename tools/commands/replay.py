"""`swarm replay`: re-publish a recording on a bus of its own, or --verify its decisions."""

from __future__ import annotations

import argparse
import sys

from swarm.net.commands import endpoints, foxglove_address
from swarm.planners.config import OptionError
from tools import replay
from tools.recording import RecordingError, step_ranges


def run(args: argparse.Namespace) -> int:
    if args.speed < 0:
        raise OptionError(f"--speed must be >= 0, got {args.speed}")
    if args.listen:
        endpoints([args.listen], "--listen")
        if not args.listen.startswith("tcp/"):
            raise OptionError(f"--listen {args.listen}: a replay's bus is a plain local one, tcp/IP:PORT (the "
                              "recorded messages keep their signatures)")
    if args.foxglove is not None:
        if args.verify or args.listen:
            raise OptionError("--foxglove serves the recording to Foxglove: drop --verify/--listen")
        return serve_foxglove(args.file, *foxglove_address(args.foxglove))
    try:
        rec = replay.load(args.file)
        if args.verify:
            return verify(args.file, rec)
        sent = replay.publish(rec, args.speed, args.listen, args.wait)
    except RecordingError as e:
        raise OptionError(str(e)) from None
    print(f"{args.file}: re-published {sent} samples of run {rec.run}")
    return 0


def verify(file: str, rec) -> int:
    """Re-run every decision of ``rec`` with the core; 0 only if every recorded one matches."""
    v = replay.verify(rec)
    for m in v.mismatches[:20]:
        print(f"mismatch: {m}")
    verdict = ("all match" if v.ok else f"{len(v.mismatches)} mismatches" if v.mismatches
               else "nothing to verify (no complete step recorded)")
    tail = "" if v.unverified_tail is None else (f" (the recording stops inside step {v.unverified_tail}: "
                                                 f"steps from {v.unverified_tail} on not recorded whole, not verified)")
    if v.missing:
        tail += f"; steps {step_ranges(v.missing)} are not recorded whole: not verified"
        if v.stopped:
            tail += f", nor any after them ({v.stopped})"
        elif v.unverified:
            tail += (f", nor {step_ranges(v.unverified)} after them (the next step with the shared state recorded "
                     "is where it goes on)")
    n_skip = len(v.skipped)
    skipped = f" ({n_skip} turn{'s' if n_skip != 1 else ''} of robots that made no move gone around)" if n_skip else ""
    handed = f"{v.parts} parts" if v.parts else f"{v.tokens} tokens"  # local chains hand on parts
    print(f"{file}: {v.decisions} decisions and {handed} re-run with the core: {verdict}{skipped}{tail}")
    return 0 if v.ok else 1


def serve_foxglove(file: str, host: str, port: int) -> int:
    """`replay --foxglove`: serve until Ctrl-C (exit 0); a port in use or an unusable file is
    one line and exit 2."""
    from tools.foxglove import player

    def ready(bound: int, summary) -> None:
        print(f"{file}: {summary.steps} steps of run {summary.run or '?'} ({summary.robots} robots) served to "
              f"Foxglove at ws://{host}:{bound} with playback controls (Open connection > Foxglove WebSocket; "
              "layout: tools/foxglove/layout.json); Ctrl-C to stop", file=sys.stderr, flush=True)

    try:
        player.serve(file, host, port, on_ready=ready)
    except KeyboardInterrupt:  # Ctrl-C: the server is stopped on the way out
        pass
    except RecordingError as e:
        raise OptionError(str(e).splitlines()[0]) from None
    except RuntimeError as e:
        raise OptionError(f"--foxglove {host}:{port}: cannot listen there ({e})") from None
    except OSError as e:
        raise OptionError(f"{e.filename or file}: {e.strerror or e}") from None
    return 0
