"""`swarm bench`'s command line (tools/bench/cli.py): one mode at most, its own options only,
every usage error one line on stderr and exit code 2."""

from __future__ import annotations

import argparse

import pytest

from tools.bench import cli as bench


def _args(**kw) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args([])
    for k, v in kw.items():
        setattr(args, k, v)
    return args


def test_defaults():
    args = _args()
    assert args.trials == 50 and args.tables == "3,4" and args.out == "out/bench" and args.extend == 3
    assert args.jobs is None and args.algorithms is None and not args.timing
    assert bench.mode_of(args) == bench.TABLES


#: The README's commands, each with the mode it runs.
README = {
    "": bench.TABLES,
    "--extend 1": bench.TABLES,
    "--timing": bench.TIMING,
    "--swarm": bench.SWARM,
    "--faults": bench.FAULTS,
    "--sight 0,1,2,all": bench.SIGHT,
    "--rows 4:40x30,4:40x40 --algorithms binswarm --set binswarm.replan_every=1": bench.TABLES,
    "--timing --algorithms binswarm --timing-grids 20x20,40x40,200x200 --timing-robots 4,50": bench.TIMING,
    "--swarm --algorithms binswarm --swarm-robots 4,8 --swarm-steps 40": bench.SWARM,
    "--swarm --swarm-robots 32 --swarm-steps 30 --swarm-record": bench.SWARM,
    "--sight 0,1,2,4,all --rows 4:40x30,4:40x40": bench.SIGHT,
    "--faults kill:robot1@3 --fault-steps 8 --swarm-map random:20x20:seed=2": bench.FAULTS,
    "--trials 50 --sight 0": bench.SIGHT,  # an option at its default value is still given: allowed here
}


@pytest.mark.parametrize("line", README)
def test_readme_commands_pick_their_mode(line):
    from swarm.cli import build_parser

    args = build_parser().parse_args(["bench", *line.split()])
    assert bench.mode_of(args) == README[line]


@pytest.mark.parametrize("argv, words", [
    (["--timing", "--swarm"], ("--timing", "--swarm")),
    (["--faults", "--sight", "1"], ("--faults", "--sight")),
    (["--swarm-robots", "4", "--faults"], ("--swarm-robots", "--faults")),
    (["--fault-steps", "10", "--timing"], ("--fault-steps", "--timing")),
    (["--sight", "1", "--timing"], ("--sight", "--timing")),
    (["--timing-steps", "5"], ("--timing-steps", "the tables")),  # a mode's option without its mode
    (["--trials", "50", "--swarm"], ("--trials", "--swarm")),  # even at its default value
    (["--swarm", "--no-plots"], ("--no-plots", "--swarm")),
    (["--faults", "--swarm-record"], ("--swarm-record", "--faults")),
    (["--sight", "0", "--algorithms", "binswarm"], ("--algorithms", "--sight")),
    (["--sight", "0", "--chunk", "2"], ("--chunk", "--sight")),
])
def test_two_modes_or_an_option_of_another_mode_is_a_usage_error(argv, words, capsys):
    from swarm.cli import main

    for run in (lambda: main(["bench", *argv]), lambda: bench.main(argv)):
        assert run() == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and all(w in err for w in words) and "Traceback" not in err, err


def test_two_modes_in_a_namespace(capsys):
    assert bench.run(_args(timing=True, swarm=True)) == 2
    assert "two modes" in capsys.readouterr().err


@pytest.mark.parametrize("kw, word", [
    ({"trials": 0}, "--trials"),
    ({"trials": -3}, "--trials"),
    ({"jobs": 0}, "--jobs"),
    ({"algorithms": "proposed,nonesuch"}, "nonesuch"),
    ({"tables": "5"}, "table"),
    ({"tables": "x"}, "--tables"),
    ({"rows": "3:9"}, "--rows"),
    ({"chunk": 0}, "--chunk"),
    ({"extend": 0}, "--extend"),
    ({"timing": True, "timing_grids": "20by20"}, "--timing-grids"),
    ({"timing": True, "timing_steps": 0}, "--timing-steps"),
    ({"timing": True, "algorithms": "nonesuch"}, "nonesuch"),
    ({"swarm": True, "algorithms": "oracle"}, "ground truth"),
    ({"planner_options": ["binswarm.nope=1"]}, "nope"),
])
def test_bad_input_exit_code_2(kw, word, tmp_path, capsys):
    kw.setdefault("out", str(tmp_path))
    assert bench.run(_args(quiet=True, **kw)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and word in err and "Traceback" not in err


def test_bad_input_via_argv(tmp_path, capsys):
    assert bench.main(["--trials", "0", "--out", str(tmp_path)]) == 2
    assert "--trials" in capsys.readouterr().err


def test_namespace_without_all_options(tmp_path, capsys):
    """run() fills options a hand-made Namespace leaves out (e.g. `run(Namespace(trials=0))`)."""
    assert bench.run(argparse.Namespace(trials=0)) == 2


def test_cli_wires_bench(tmp_path, capsys):
    cli = pytest.importorskip("swarm.cli")
    if not hasattr(cli, "main"):
        pytest.skip("swarm.cli has no main()")
    assert cli.main(["bench", "--trials", "0", "--out", str(tmp_path)]) == 2
