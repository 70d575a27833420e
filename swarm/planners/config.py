"""A run's algorithm configuration and its one conversion to and from options and dicts.

`swarm sim`, `swarm launch`, `swarm bench` and the processes of a swarm all read the same
``PlannerConfig``: the command line builds it here (:func:`add_algorithm_arguments`,
:func:`config_from_args`), the bus and the recordings carry it as the dict of
:func:`config_to_dict`, and :func:`config_from_dict` / :func:`parse_options` validate what comes
back (msgspec, strict: a bool is no number, an int will do for a float). Errors are
:class:`OptionError`, one line naming the option.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field, fields
from typing import Any, TypeVar

import msgspec

from swarm.core.bin import BinParams
from swarm.core.chains import CHAIN_MODES
from swarm.core.dmpc import DmpcParams

T = TypeVar("T")


class OptionError(ValueError):
    """An option or configuration value that cannot be used; str() is one line naming it."""


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that parameterises a run's algorithm (recorded with every run)."""

    bin: BinParams = field(default_factory=BinParams)
    dmpc: DmpcParams = field(default_factory=DmpcParams)
    options: dict[str, Any] = field(default_factory=dict)  # planner name -> its knobs (``--set``)
    #: ``single``: the paper's one decision chain; ``local``: waves of robots that cannot influence
    #: each other decide at once (swarm.core.chains)
    chains: str = "single"

    def __post_init__(self) -> None:
        if self.chains not in CHAIN_MODES:
            raise OptionError(f"chains: expected one of {', '.join(CHAIN_MODES)}, got {self.chains!r}")


def convert(value: Any, cls: type[T], what: str) -> T:
    """``value`` (a dict from the bus, a file or the command line) as a ``cls``, validated."""
    if isinstance(value, dict):
        unknown = set(value) - {f.name for f in fields(cls)}  # dataclasses ignore them otherwise
        if unknown:
            raise OptionError(f"{what}: unknown option(s) {', '.join(sorted(unknown))} "
                              f"(known: {', '.join(sorted(f.name for f in fields(cls)))})")
    try:
        return msgspec.convert(value, cls, strict=True)
    except (msgspec.ValidationError, ValueError, TypeError) as e:
        raise OptionError(f"{what}: {_plain(str(e), what)}") from None


def _plain(message: str, what: str) -> str:
    """msgspec's "Expected `float`, got `str` - at `$.beta`" as "beta: expected float, got str"."""
    text, _, where = message.partition(" - at `$")
    text = text.replace("`", "")
    text = text[:1].lower() + text[1:]
    return f"{where.strip('.`[]')}: {text}" if where else text


def parse_options(cls: type[T], planner: str, options: dict[str, Any]) -> T:
    """``options[planner]`` as the planner's frozen Params dataclass ``cls``."""
    return convert(dict(options.get(planner, {})), cls, planner)


def config_to_dict(config: PlannerConfig) -> dict[str, Any]:
    """A msgpack/JSON-friendly form (sent to robots, stored in recordings)."""
    out = {"bin": asdict(config.bin), "dmpc": asdict(config.dmpc), "options": dict(config.options)}
    if config.chains != "single":  # left off for the paper's chain: older readers and records agree
        out["chains"] = config.chains
    return out


def config_from_dict(d: dict[str, Any]) -> PlannerConfig:
    """Inverse of :func:`config_to_dict`; an unknown or ill-typed field is an OptionError."""
    if not isinstance(d, dict):
        raise OptionError(f"configuration: expected a mapping, got {type(d).__name__}")
    options = d.get("options", {})
    if not isinstance(options, dict) or not all(isinstance(v, dict) for v in options.values()):
        raise OptionError("configuration: options must map planner names to mappings")
    chains = d.get("chains", "single")
    if not isinstance(chains, str):
        raise OptionError(f"chains: expected a string, got {type(chains).__name__}")
    return PlannerConfig(convert(d.get("bin", {}), BinParams, "bin"), convert(d.get("dmpc", {}), DmpcParams, "dmpc"),
                         dict(options), chains)


def add_algorithm_arguments(p: argparse.ArgumentParser) -> None:
    """The algorithm's parameters; defaults come from the core's dataclasses (one source)."""
    b, d = BinParams(), DmpcParams()
    a = p.add_argument_group("algorithm parameters")
    a.add_argument("--horizon", type=int, default=d.horizon, metavar="L", help=f"DMPC look-ahead L (default {d.horizon}; 8^L sequences)")
    a.add_argument("--beta1", type=float, default=d.beta1, help=f"weight of the activity gain J1 (default {d.beta1})")
    a.add_argument("--beta2", type=float, default=d.beta2, help=f"weight of the turn cost J2 (default {d.beta2})")
    a.add_argument("--bin-time", type=float, default=b.time, metavar="T",
                   help=f"BIN time integrated per robot step (default {b.time:g} = {b.time * b.A:g}/A)")
    a.add_argument("--bin-substeps", type=int, default=b.substeps, metavar="N", help=f"sub-steps per robot step (default {b.substeps})")
    a.add_argument("--bin-scheme", choices=("exact", "euler"), default=b.scheme,
                   help="exact: solution of eq. (4) with frozen neighbour input (stays in [-D,B]); euler: forward Euler")
    a.add_argument("--set", action="append", default=[], metavar="PLANNER.KEY=VALUE", dest="planner_options",
                   help="a planner's knob, repeatable, e.g. binswarm.replan_every=10 or frontier.beta=0.3 "
                        "(the fields of each planner's Params dataclass in swarm/planners/)")
    a.add_argument("--chains", choices=CHAIN_MODES, default="single",
                   help="single: the paper's one decision chain down all robots (default); local: robots too far "
                        "apart to influence each other decide at once, in waves (proposed with the local VBIN, "
                        "bin, dmpc, random; the same paths in sim and launch)")


def config_from_args(args: argparse.Namespace, planners: tuple[str, ...]) -> PlannerConfig:
    """The options of :func:`add_algorithm_arguments` as a PlannerConfig; ``planners`` are the
    names ``--set`` may address."""
    try:
        bin_params = BinParams(time=args.bin_time, substeps=args.bin_substeps, scheme=args.bin_scheme)
        dmpc = DmpcParams(horizon=args.horizon, beta1=args.beta1, beta2=args.beta2, q_max=bin_params.B)
    except ValueError as e:
        raise OptionError(str(e)) from None
    return PlannerConfig(bin=bin_params, dmpc=dmpc, options=planner_options(args.planner_options, planners),
                         chains=getattr(args, "chains", "single"))


def planner_options(items: list[str], planners: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    """``--set PLANNER.KEY=VALUE`` items as PlannerConfig.options; a VALUE is read as JSON when it
    parses (10, 0.3, true, "text"), else taken as text."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, _, rest = item.partition(".")
        key, eq, text = rest.partition("=")
        if not (name and key and eq):
            raise OptionError(f"--set {item!r}: expected PLANNER.KEY=VALUE, e.g. binswarm.replan_every=10")
        if name not in planners:
            raise OptionError(f"--set {item!r}: unknown planner {name!r}: choose one of {', '.join(planners)}")
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        out.setdefault(name, {})[key] = value
    return out


__all__ = ["OptionError", "PlannerConfig", "add_algorithm_arguments", "config_from_args", "config_from_dict",
           "config_to_dict", "convert", "parse_options", "planner_options"]
