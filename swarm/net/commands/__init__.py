"""The handlers of the commands that start the processes of a swarm run.

`swarm world`, `robot`, `record` and `rogue` have a module each here, with a ``run(args)``, so
that a process imports only what it runs: a robot neither the recorder's mcap nor the tools.
This module holds the checks of the options they share. A bad option is an OptionError: one
line on stderr and exit code 2.
"""

from __future__ import annotations

from pathlib import Path

from swarm.net.credentials import CredentialError, Credentials
from swarm.net.protocol import RUN_ID
from swarm.net.transport import lease_ms, parse_endpoint, scheme_of
from swarm.planners.config import OptionError


def endpoints(values: list[str] | None, what: str) -> list[str]:
    """The router endpoints given to ``what`` (e.g. --connect), each checked to be tcp/HOST:PORT;
    and the session's lease from the environment (every process that connects opens a session)."""
    try:
        lease_ms()
    except ValueError as e:
        raise OptionError(str(e)) from None
    for v in values or []:
        try:
            parse_endpoint(v)
        except ValueError as e:
            raise OptionError(f"{what}: {e}") from None
    return list(values or [])


def check_run_id(run: str) -> str:
    """``run`` if it can be part of the run's key expressions."""
    if not RUN_ID.match(run):
        raise OptionError(f"--run {run!r}: use 1-64 letters, digits, '-' or '_'")
    return run


def credentials_for(directory: str | None, role: str, endpoints: list[str], check: bool = True) -> Credentials | None:
    """``role``'s credentials in ``directory`` (--credentials), checked to fit the endpoints: tls/
    ones need credentials, tcp/ ones (an --insecure run) take none."""
    schemes = {scheme_of(e) for e in endpoints}
    if directory is None:
        if "tls" in schemes:
            raise OptionError("tls/ endpoints need --credentials DIR (made by `swarm credentials init/issue`)")
        return None
    if "tcp" in schemes:
        raise OptionError("--credentials is for tls/ endpoints: a tcp/ endpoint is an insecure run's")
    try:
        return Credentials.of(Path(directory), role, check)
    except CredentialError as e:
        raise OptionError(f"--credentials: {e}") from None


FOXGLOVE_HOST = "127.0.0.1"  # a --foxglove PORT alone listens here


def foxglove_address(value: str) -> tuple[str, int]:
    """``[HOST:]PORT`` of a Foxglove WebSocket server (--foxglove): host 127.0.0.1 unless given,
    an IP address (the server binds it), port 1-65535."""
    import ipaddress

    host, _, port = value.rpartition(":")
    host = host.strip("[]") or FOXGLOVE_HOST
    try:
        ipaddress.ip_address(host)
    except ValueError:
        raise OptionError(f"--foxglove {value}: {host!r} is not an IP address (e.g. 127.0.0.1:8765, or a port "
                          "alone)") from None
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise OptionError(f"--foxglove {value}: expected [HOST:]PORT with a port 1-65535, e.g. 127.0.0.1:8765")
    return host, int(port)


def check_fps(fps: float) -> float:
    """A live view's frame rate (--fps / --foxglove-fps): steps drawn a second, 0.1-1000."""
    if not 0.1 <= fps <= 1000:
        raise OptionError(f"the live view's frame rate must be 0.1-1000 steps a second, got {fps:g}")
    return fps
