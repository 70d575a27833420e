"""User mistakes end in one line on stderr and exit code 2; never a traceback."""

import json

import pytest

from swarm.cli import main

BAD = {
    "missing map": (["--map", "nope/missing.map"], "missing.map"),
    "malformed map": (None, "bad.map:"),
    "bad random spec": (["--map", "random:20by20"], "random:20by20"),
    "start on obstacle": (["--map", "OBST", "--starts", "0,0;2,2"], "obstacle"),
    "start outside": (["--starts", "0,0;25,3"], "outside"),
    "duplicate starts": (["--starts", "3,3;3,3"], "twice"),
    "garbled starts": (["--starts", "3;4"], "row,col"),
    "unknown algorithm": (["--algorithm", "magic"], "unknown algorithm"),
    "zero robots": (["--robots", "0"], "--robots"),
    "too many robots": (["--map", "OBST", "--robots", "20"], "free cells"),
    "negative steps": (["--steps", "-1"], "--steps"),
    "negative seed": (["--seed", "-4"], "--seed"),
    "robots vs starts": (["--robots", "3", "--starts", "1,1;2,2"], "--starts"),
    "not a number": (["--robots", "four"], "invalid int"),
    "bad horizon": (["--horizon", "0"], "horizon"),
    "unknown planner knob": (["--algorithm", "binswarm", "--set", "binswarm.nope=1"], "nope"),
    "knob of the wrong type": (["--algorithm", "frontier", "--set", "frontier.beta=much"], "expected float"),
    "knob out of range": (["--algorithm", "binswarm", "--set", "binswarm.replan_every=-1"], "replan_every"),
    "knob of no planner": (["--set", "magic.x=1"], "unknown planner"),
    "knob without value": (["--set", "binswarm.replan_every"], "PLANNER.KEY=VALUE"),
}


@pytest.fixture
def maps(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n.x.\n...\n")
    obst = tmp_path / "obst.map"
    obst.write_text("type octile\nheight 3\nwidth 4\nmap\n@...\n....\n..@.\n")
    return {"bad": str(bad), "obst": str(obst)}


@pytest.mark.parametrize("case", BAD)
def test_bad_input_is_one_line_exit_2(case, maps, capsys):
    argv, needle = BAD[case]
    if argv is None:
        argv = ["--map", maps["bad"]]
    argv = [maps["obst"] if a == "OBST" else a for a in argv]
    code = main(["sim", "--no-files", *argv])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0] and "Traceback" not in err


def test_unwritable_outputs_are_one_line_before_the_run(tmp_path, capsys):
    """Each is refused before any step runs (sim and launch check alike), never a traceback."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    (tmp_path / "a_dir").mkdir()
    cases = [(["--json", str(a_file / "run.json")], "is not a directory"),
             (["--json", str(tmp_path / "a_dir")], "is a directory"),
             (["--plot", str(tmp_path / "x.map")], "expected a .png or .pdf or .svg file"),
             (["--plot", str(a_file / "deeper" / "fig.png")], "is not a directory")]
    for command in ("sim", "launch"):
        for argv, needle in cases:
            code = main([command, "--steps", "3", *argv])
            err = capsys.readouterr().err
            assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (command, argv, err)
    for argv, needle in [(["--record", str(a_file / "r.mcap")], "is not a directory"),
                         (["--record", str(tmp_path / "r.txt")], "expected a .mcap file"),
                         (["--listen", "tcp/notanip:1", "--insecure"], "is not an IP address")]:
        code = main(["launch", "--steps", "3", *argv])
        err = capsys.readouterr().err
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert main(["export", str(tmp_path / "none.mcap"), "--foxglove", str(tmp_path / "a_dir")]) == 2
    assert "is a directory" in capsys.readouterr().err


def test_launch_help_offers_only_what_launch_runs(capsys):
    assert main(["launch", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "oracle" not in out and "binswarm" in out and "Fig. 5" in out and "--insecure" in out


def test_argparse_errors_are_one_line(capsys):
    assert main(["sim", "--robots"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_sim_writes_json_and_plot(tmp_path, capsys):
    out, png = tmp_path / "r.json", tmp_path / "f.png"
    assert main(["sim", "--steps", "12", "--json", str(out), "--plot", str(png)]) == 0
    stdout = capsys.readouterr().out
    assert "coverage" in stdout.splitlines()[0]
    doc = json.loads(out.read_text())
    assert doc["steps"] == 12 and len(doc["robots"]) == 4
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sim_default_writes_next_to_each_other(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sim", "--steps", "5"]) == 0
    assert (tmp_path / "out/sim/run.json").exists() and (tmp_path / "out/sim/fig5.png").exists()


def test_public_map_runs(capsys):
    from pathlib import Path

    maps_dir = Path(__file__).resolve().parents[1].parent / "shared" / "maps"
    if not maps_dir.exists():
        pytest.skip("shared maps not present")
    assert main(["sim", "--no-files", "--map", str(maps_dir / "room-32-32-4.map"), "--steps", "20"]) == 0


def test_set_reaches_the_planner(tmp_path, capsys):
    """``--set`` changes the planner's knobs (here frontier's cost weight changes the paths)."""
    docs = []
    for extra in ([], ["--set", "frontier.beta=2.0"]):
        out = tmp_path / f"run{len(docs)}.json"
        assert main(["sim", "--algorithm", "frontier", "--map", "random:20x20:seed=3", "--json", str(out),
                     "--no-files", *extra]) == 0
        docs.append(json.loads(out.read_text()))
    assert docs[0]["robots"] != docs[1]["robots"]


def test_every_command_has_a_handler():
    """The dispatch table names a function for every sub-command, and each one resolves."""
    from swarm.cli import COMMANDS, build_parser, handler

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)
    for command in COMMANDS:
        assert callable(handler(command)), command


def test_option_errors_of_a_handler_are_usage_errors(monkeypatch, capsys):
    from swarm import cli
    from swarm.planners.config import OptionError

    def refuse(args):
        raise OptionError("--steps: too many")

    monkeypatch.setattr(cli, "handler", lambda command: refuse)
    assert main(["sim", "--no-files"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["swarm sim: error: --steps: too many"]
