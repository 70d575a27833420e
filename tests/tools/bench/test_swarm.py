import csv
import json

from swarm.cli import main
from tools.bench.swarm import PHASES, SwarmRow, format_row, markdown, rx_text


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
        # what scale costs: CPU of the whole tree, peak RSS, the chain's hops (every robot), no failure
        cpu = float(r["cpu_ms_per_step"])
        assert cpu > 0 and float(r["cpu_robots_ms_per_step"]) > 0 and float(r["cpu_total_s"]) * 1e3 > cpu
        assert float(r["cpu_robots_ms_per_step"]) < cpu  # the supervisor and the world take their share
        assert 0 < float(r["rss_median_mb"]) <= float(r["rss_max_mb"]) < 2000
        assert float(r["chain_hops"]) == float(r["robots"]) and float(r["chain_ms_per_hop"]) > 0
        assert float(r["wall_ms_per_step"]) > 0 and r["failed"] == "" and r["deadline_s"] == "1"
        # every robot hears the step's observations, the step event and (but the first) its token
        assert float(r["rx_bytes_per_robot_step"]) > 0 and 2 <= float(r["rx_msgs_per_robot_step"]) <= 4
    assert "same paths" in out and "CPU ms/step" in out
    md = (tmp_path / "proposed" / "swarm.md").read_text()
    assert "| 2 |" in md and "| 3 |" in md and "CPU per step" in md and "robot peak RSS" in md
    doc = json.loads((tmp_path / "proposed" / "swarm.json").read_text())
    assert [row["robots"] for row in doc["rows"]] == [2, 3] and doc["rows"][0]["hops"] == 2
    # secured, as `swarm launch` is, and once more --insecure (the default --swarm-security both)
    assert all(r["secure"] == "True" and float(r["insecure_step_median_ms"]) > 0 and r["security_pairs"] == "1"
               and float(r["secured_step_median_ms"]) == float(r["step_ms_median_ms"]) for r in rows)
    assert "security costs" in out and "--insecure step" in md


def test_security_pairs_alternate_and_take_medians(tmp_path, capsys):
    code = main(["bench", "--swarm", "--swarm-robots", "2", "--swarm-steps", "4", "--swarm-map", "random:20x20:seed=2",
                 "--swarm-pairs", "2", "--out", str(tmp_path)])
    assert code == 0
    (r,) = json.loads((tmp_path / "proposed" / "swarm.json").read_text())["rows"]
    assert r["pairs"] == 2 and r["secured_step_ms"] > 0 and r["insecure_step_ms"] > 0
    assert "2 pairs" in capsys.readouterr().out
    code = main(["bench", "--swarm", "--swarm-robots", "2", "--swarm-steps", "4", "--swarm-map", "random:20x20:seed=2",
                 "--swarm-security", "off", "--out", str(tmp_path / "off")])
    assert code == 0
    (r,) = json.loads((tmp_path / "off" / "proposed" / "swarm.json").read_text())["rows"]
    assert r["secure"] is False and r["insecure_step_ms"] is None and r["pairs"] == 0


def test_pairs_run_abba():
    from tools.bench.swarm import abba

    assert [abba(n) for n in (1, 2, 3)] == ["B", "BBA", "BBAAB"]  # after the row's own run, an A


def test_live_view_runs_alternate_abba_and_report_the_viewer(tmp_path, capsys):
    """--swarm-foxglove 2: the row's run, then watched, watched, unwatched (ABBA), a client in a
    process of its own; the medians, the viewer's CPU and what the client received."""
    code = main(["bench", "--swarm", "--swarm-robots", "2", "--swarm-steps", "30", "--swarm-map", "random:20x20:seed=2",
                 "--swarm-security", "on", "--swarm-foxglove", "2", "--out", str(tmp_path)])
    assert code == 0
    (r,) = json.loads((tmp_path / "proposed" / "swarm.json").read_text())["rows"]
    assert r["view_pairs"] == 2 and len(r["view_runs_ms"]["viewed"]) == len(r["view_runs_ms"]["unviewed"]) == 2
    assert r["viewed_step_ms"] > 0 and r["unviewed_step_ms"] > 0 and r["view_cpu_ms"] > 0
    assert r["view_kb_per_step"] > 0  # the client saw the run
    out = capsys.readouterr().out
    assert "KB/step, viewer CPU" in out and "2 pairs" in out
    assert "live view step (viewer costs)" in (tmp_path / "proposed" / "swarm.md").read_text()
    assert main(["bench", "--swarm", "--swarm-foxglove", "-1"]) == 2


def test_swarm_rows_show_what_is_missing_and_failures():
    """No rx counts: "—"; a size whose run failed keeps its one-line reason in every output."""
    nan = float("nan")
    phases = {k: nan for k in PHASES}
    row = SwarmRow(96, 20, nan, phases, phases, 3.0, False, map="random:40x40:seed=1",
                   failed="no progress since step 12 for 34 s (limit 34 s; robots up 96/96)")
    assert rx_text(row) == "—" and "FAILED: no progress since step 12" in format_row(row)
    assert "failed: no progress since step 12" in markdown([row], "proposed", "random:40x40:seed=1")
    row.rx = {"rx_bytes": 1234.0, "rx_msgs": 7.0}
    assert rx_text(row) == "1234/7"


def test_swarm_bench_bad_input(capsys):
    assert main(["bench", "--swarm", "--swarm-robots", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert main(["bench", "--swarm", "--swarm-deadline", "0"]) == 2
    assert "--swarm-deadline" in capsys.readouterr().err
    assert main(["bench", "--faults", "--swarm-deadline", "2"]) == 2  # an option of --swarm only
    assert main(["bench", "--swarm", "--swarm-pairs", "0"]) == 2
    assert "--swarm-pairs" in capsys.readouterr().err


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


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    import os

    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                stat = open(f"/proc/{d}/stat").read()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d))
    return out


def test_sigterm_stops_a_bench_swarm_and_every_process_it_started(tmp_path):
    """Like `swarm launch`, a swarm bench that gets SIGTERM mid-run stops its robots, world and
    router first, then exits 130 with one line (it used to die at once and leave them running)."""
    import os
    import signal
    import subprocess
    import sys
    import time

    started: list[int] = []
    bench = subprocess.Popen([sys.executable, "-m", "swarm.cli", "bench", "--swarm", "--swarm-robots", "3",
                              "--swarm-steps", "3000", "--swarm-security", "off", "--swarm-map", "random:20x20:seed=2",
                              "--out", str(tmp_path)], stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(_children(bench.pid)) < 4 and time.monotonic() < deadline:  # the world and 3 robots
            time.sleep(0.2)
        started = _children(bench.pid)
        assert len(started) >= 4
        time.sleep(1.0)
        t0 = time.monotonic()
        bench.send_signal(signal.SIGTERM)
        _, err = bench.communicate(timeout=15)
        assert time.monotonic() - t0 < 5
        assert bench.returncode == 130 and "swarm bench: stopped (SIGTERM)" in err and "Traceback" not in err
        time.sleep(0.5)
        assert not [p for p in started if os.path.exists(f"/proc/{p}") and
                    open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"]
    finally:  # whatever went wrong, nothing it started stays (by PID: the children it had)
        for p in set(started) | (set(_children(bench.pid)) if bench.poll() is None else set()):
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if bench.poll() is None:
            bench.kill()
            bench.wait()
