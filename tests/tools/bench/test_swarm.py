import csv

from swarm.cli import main


def test_swarm_bench_measures_a_real_swarm(tmp_path, capsys):
    code = main(["bench", "--swarm", "--swarm-robots", "2,3", "--swarm-steps", "4", "--swarm-map", "random:20x20:seed=2",
                 "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    rows = list(csv.DictReader(open(tmp_path / "proposed" / "swarm.csv")))
    assert [r["robots"] for r in rows] == ["2", "3"]
    for r in rows:
        assert r["identical_paths"] == "True"
        assert float(r["step_ms_median_ms"]) > 0 and float(r["startup_s"]) > 0
        parts = sum(float(r[f"{k}_median_ms"]) for k in ("sense", "exchange", "chain_ms", "move_ms"))
        assert parts <= float(r["step_ms_median_ms"]) * 1.5
    assert "same paths" in out


def test_swarm_bench_bad_input(capsys):
    assert main(["bench", "--swarm", "--swarm-robots", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_swarm_bench_recordings_are_whole_runs(tmp_path, capsys):
    """The bench's recordings carry the run's metadata, so they analyse and verify like a launch's."""
    from tools.recording import read_recording
    from tools.replay import verify

    code = main(["bench", "--swarm", "--swarm-robots", "2", "--swarm-steps", "4", "--swarm-map", "random:20x20:seed=2",
                 "--swarm-record", "--out", str(tmp_path)])
    assert code == 0
    rec = read_recording(tmp_path / "proposed" / "swarm-2.mcap")
    assert rec.meta["algorithm"] == "proposed" and rec.meta["robots"] == "2"
    v = verify(rec)
    assert v.ok and v.decisions == 2 * 4
