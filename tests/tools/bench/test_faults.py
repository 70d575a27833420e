import csv

from swarm.cli import main


def test_fault_bench_runs_each_fault_against_a_clean_run(tmp_path, capsys):
    code = main(["bench", "--faults", "kill:robot1@3,garbage:all@1", "--fault-steps", "8",
                 "--swarm-map", "random:20x20:seed=2", "--out", str(tmp_path)])
    assert code == 0
    rows = list(csv.DictReader(open(tmp_path / "faults" / "faults.csv")))
    assert [r["fault"] for r in rows] == ["none", "kill:robot1@3", "garbage:all@1"]
    # Under garbage the paths stay the clean ones unless a busy machine makes a robot miss the 1 s
    # deadline (tests/faults checks the exact equality with a generous deadline).
    assert rows[1]["died"] == "[1]" and rows[2]["died"] == "[]"
    assert (tmp_path / "faults" / "clean.mcap").exists()
    assert all(r["verified"].startswith("all ") for r in rows), [r["verified"] for r in rows]
    assert "recording verifies" in capsys.readouterr().out


def test_fault_bench_bad_spec(capsys):
    assert main(["bench", "--faults", "explode:robot1@3"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_a_freeze_row_says_how_soon_the_robot_moves_again(tmp_path, capsys):
    """A freeze longer than the 1 s lease, in a run long enough to see the robot come back."""
    code = main(["bench", "--faults", "stop:robot2@5:1.2s", "--fault-steps", "400",
                 "--swarm-map", "random:40x40:seed=1", "--out", str(tmp_path)])
    assert code == 0
    rows = list(csv.DictReader(open(tmp_path / "faults" / "faults.csv")))
    assert rows[0]["back_s"] == "" and rows[1]["died"] == "[]"
    assert 0 < float(rows[1]["back_s"]) < 30  # it moved again, after the SIGCONT (how soon: a figure, not a test)
    assert "moving again" in capsys.readouterr().out
