"""`swarm credentials init DIR` and `swarm credentials issue DIR --role ROLE`: the CA and the
certificates of a multi-host swarm (a launch on one host makes its own, in memory)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from swarm.net.credentials import CA_CERT, CA_KEY, Authority, CredentialError
from swarm.planners.config import OptionError


def run(args: argparse.Namespace) -> int:
    try:
        if args.action == "init":
            return init(Path(args.dir), args.force)
        return issue(Path(args.dir), args.role, tuple(args.host), Path(args.out) if args.out else None)
    except CredentialError as e:
        raise OptionError(str(e)) from None


def init(directory: Path, force: bool) -> int:
    if (directory / CA_KEY).exists() and not force:
        raise CredentialError(f"{directory} already holds a CA ({CA_KEY}); --force replaces it and every "
                              "certificate it issued stops being admitted")
    Authority.new(f"binswarm CA {directory.resolve().name}").save(directory)
    print(f"CA: {directory / CA_CERT} (public) and {directory / CA_KEY} (private: keep it on this host)")
    return 0


def issue(directory: Path, role: str, hosts: tuple[str, ...], out: Path | None) -> int:
    ca = Authority.load(directory)
    target = out or directory
    ident = ca.issue(role, hosts)
    ident.write(target)
    if out is not None:
        Authority(ca.cert, None).save(target)  # the CA's certificate goes with it, never its key
        (directory / f"{role}.pem").write_bytes(ident.cert_pem)  # the launch's recording carries it
    print(f"{role}: {target / (role + '.pem')} and {target / (role + '.key')}; copy {target} (without "
          f"{CA_KEY}) to the host that runs {role}", file=sys.stdout)
    return 0
