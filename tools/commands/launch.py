"""`swarm launch`: check every option, then let the supervisor run the real swarm.

Everything the user can get wrong (scenario, knobs, faults, endpoints) is checked here, before a
process starts; the result is then written and plotted like `swarm sim`'s.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import socket
import sys
import threading
import time

from swarm.net.commands import check_fps, check_run_id, endpoints, foxglove_address
from swarm.net.credentials import Authority, CredentialError, private_dir
from swarm.net.transport import parse_endpoint, scheme_of
from swarm.net.faults import FaultSpecError, parse_fault
from swarm.net.supervisor import LaunchError, Supervisor, Terminated, install_signal_handlers, new_run_id, write_result
from swarm.planners import planner_class
from swarm.planners.config import OptionError
from swarm.sim import bin_snapshots_from_paths
from tools.commands import check_output, check_run_outputs, planner_config, scenario_from
from tools.plots import plot_fig5, pyplot

log = logging.getLogger("swarm")


def check_security(args: argparse.Namespace) -> None:
    """--listen, --credentials, --keep-credentials and --insecure fit together (OptionError if not)."""
    if args.insecure and (args.credentials or args.keep_credentials):
        raise OptionError("--insecure runs without credentials: drop --credentials/--keep-credentials")
    if args.listen:
        endpoints([args.listen], "--listen")
        host = parse_endpoint(args.listen)[0]
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise OptionError(f"--listen {args.listen}: {host!r} is not an IP address (a router listens on an "
                              "address of this machine, e.g. tls/127.0.0.1:7447)") from None
        want = "tcp" if args.insecure else "tls"
        if scheme_of(args.listen) != want:
            raise OptionError(f"--listen {args.listen}: a{'n insecure' if args.insecure else ' secured'} run listens "
                              f"on {want}/IP:PORT" + ("" if args.insecure else " (or add --insecure)"))
    if args.external_robots and not args.insecure and not args.credentials:
        raise OptionError("--external-robots needs --credentials DIR (a CA made by `swarm credentials init DIR`, "
                          "which issues the robots' certificates), or --insecure")
    if args.credentials:
        try:
            Authority.load(args.credentials)
        except CredentialError as e:
            raise OptionError(f"--credentials: {e}") from None
    if args.keep_credentials:
        try:
            private_dir(args.keep_credentials)
        except CredentialError as e:
            raise OptionError(f"--keep-credentials: {e}") from None


def check_foxglove(value: str) -> tuple[str, int]:
    """--foxglove's address, checked to be free now (OptionError if not): a port in use would
    otherwise end the launch only once its router and recorder are up."""
    host, port = foxglove_address(value)
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as e:
            raise OptionError(f"--foxglove {value}: cannot listen on {host}:{port} ({e.strerror or e}); pick "
                              "another port, e.g. --foxglove 127.0.0.1:8766") from None
    return host, port


def write_outputs(args: argparse.Namespace, result, scenario, config, run_id: str, record: str | None,
                  announce: bool = False, summary: str | None = None) -> str:
    """The run result JSON and Fig. 5 (titled ``summary``, the printed line, if there is one)
    where --json / --plot / the defaults say; what was written."""
    written = []
    json_out = args.json or (None if args.no_files else f"out/launch/{run_id}.json")
    if json_out:
        write_result(result, json_out)
        written.append(json_out)
        if announce:
            print(f"run result: {json_out}")
    plot_out = plot_path(args, run_id)
    if plot_out:
        snapshots = bin_snapshots_from_paths(scenario.grid.obstacles, result.path_arrays(), config,
                                             {min(10, result.steps), result.steps})
        plot_fig5(scenario.grid.obstacles, result.path_arrays(), snapshots, plot_out, scenario.targets,
                  summary or result.summary(scenario.grid.obstacles))
        written.append(plot_out)
        if announce:
            print(f"plot: {plot_out}")
    return ", ".join(written) or (f"recording {record}" if record else "nothing written (--no-files)")


def plot_path(args: argparse.Namespace, run_id: str) -> str | None:
    """Where Fig. 5 goes: --plot, or beside the default result (none with --json or --no-files)."""
    if args.plot or (not args.no_files and args.json is None):
        return args.plot or f"out/launch/{run_id}.png"
    return None


def warm_plotting(sup: Supervisor, poll_s: float = 0.1) -> None:
    """Import matplotlib once the swarm is up (not while it starts, which it would slow): after a
    Ctrl-C the supervisor has 0.9 s to write the partial result and its plot, and importing
    matplotlib alone took 0.4 s of that on a busy box."""
    while sup.ready_at is None and not sup.final_seen:
        time.sleep(poll_s)
    pyplot()


def run(args: argparse.Namespace) -> int:
    scenario = scenario_from(args)
    check_run_outputs(args)
    config = planner_config(args)
    if not planner_class(args.algorithm).distributed:
        raise OptionError(f"--algorithm {args.algorithm} reads the ground truth: it runs in `swarm sim` only")
    check_security(args)
    if args.external_robots and not args.listen:
        raise OptionError(f"--external-robots needs --listen {'tcp' if args.insecure else 'tls'}/IP:PORT so that "
                          "robots can reach the router")
    try:
        faults = [parse_fault(f, scenario.robots) for f in args.fault or []]
    except FaultSpecError as e:
        raise OptionError(str(e)) from None
    if args.deadline is not None and args.deadline <= 0:
        raise OptionError(f"--deadline must be > 0, got {args.deadline}")
    foxglove = check_foxglove(args.foxglove) if args.foxglove else None
    fps = check_fps(args.foxglove_fps) if foxglove else None
    run_id = check_run_id(args.run) if args.run else new_run_id()
    record = None if args.no_record else (args.record or f"recordings/{run_id}.mcap")
    check_output(record, "--record", (".mcap",))
    sup = Supervisor(scenario, args.algorithm, config, args.listen, args.external_robots, run_id,
                     deadline_s=args.deadline, join_timeout_s=args.join_timeout, foxglove=foxglove,
                     foxglove_fps=fps,
                     progress=sys.stderr.isatty() and not args.quiet, record=record, faults=faults,
                     secure=not args.insecure, ca_dir=args.credentials, keep_credentials=args.keep_credentials)
    install_signal_handlers()
    if plot_path(args, run_id):
        threading.Thread(target=warm_plotting, args=(sup,), name="warm-plotting", daemon=True).start()
    try:
        result = sup.run()
    except LaunchError as e:
        print(f"swarm launch: failed: {e}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, Terminated) as e:
        signal_name = str(e) or "SIGINT"
        partial = sup.partial_result()
        if partial is None:
            print(f"swarm launch: stopped ({signal_name}) before the first step; all processes ended", file=sys.stderr)
            return 130
        where = write_outputs(args, partial, scenario, config, run_id, record)
        print(f"swarm launch: stopped ({signal_name}) after step {partial.steps} of {scenario.steps}; all "
              f"processes ended; the partial result (\"interrupted\": true): {where}", file=sys.stderr)
        return 130
    summary = result.summary(scenario.grid.obstacles)
    print(summary)
    if record:
        print(f"recording: {record}")
    write_outputs(args, result, scenario, config, run_id, record, announce=True, summary=summary)
    if sup.ready_at is not None:
        log.info("swarm up and ready in %.2f s", sup.ready_at - sup.started_at)
    return 0
