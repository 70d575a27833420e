"""Every process imports only what it runs: no numba, mcap or matplotlib where they are not used.

A robot or world process that imported the tools (and through them numba, mcap and matplotlib)
would take twice the memory and start far slower in a swarm of many robots. Checked on fresh
interpreters and on the processes of a real launched swarm (the shared libraries it has mapped).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, swarm_roles

HEAVY = ("numba", "mcap", "matplotlib")
VIEW = ("foxglove", "websockets")  # the live view's: only the viewer (and the tools) import them

#: the shared libraries by which a process that imported them shows it (mcap is pure Python: its
#: compression libraries stand for it)
MAPPED = {"numba": ("numba", "llvmlite"), "matplotlib": ("matplotlib",), "mcap": ("zstandard", "lz4")}


def imported_by(code: str) -> set[str]:
    """The top-level packages in sys.modules after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} | "
    probe += "{m for m in sys.modules if m.startswith('tools.')})))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    return set(json.loads(out.stdout.splitlines()[-1]))


@pytest.mark.parametrize("module", ["swarm.net.robot", "swarm.net.world", "swarm.net.commands.robot",
                                    "swarm.net.commands.world"])
def test_process_modules_import_no_tools(module):
    loaded = imported_by(f"import {module}")
    assert not loaded & {*HEAVY, *VIEW, "tools"}, sorted(loaded & {*HEAVY, *VIEW, "tools"})
    assert "cryptography" not in loaded  # they sign with libsodium (swarm.net.signing)


def test_the_viewer_imports_the_sdk_only():
    loaded = imported_by("import swarm.net.commands.view")
    assert "foxglove" in loaded and "websockets" not in loaded  # the client's, not the server's
    assert not loaded & {*HEAVY, "tools"}, sorted(loaded & {*HEAVY, "tools"})


def test_recorder_imports_mcap_only():
    loaded = imported_by("import swarm.net.commands.record")
    assert "mcap" in loaded
    assert not loaded & {"numba", "matplotlib", "tools"}, sorted(loaded & {"numba", "matplotlib", "tools"})


def test_building_the_parser_is_cheap():
    loaded = imported_by("from swarm.cli import build_parser\nbuild_parser()")
    assert not loaded & {*HEAVY, "zenoh"}, sorted(loaded & {*HEAVY, "zenoh"})


def mapped_packages(pid: int) -> set[str] | None:
    """The packages (site-packages directories) with a shared library mapped into ``pid``."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return None
    return set(re.findall(r"(?:site|dist)-packages/([^/]+)/", maps))


def heavy_in(packages: set[str]) -> set[str]:
    return {name for name, libs in MAPPED.items() if packages & set(libs)}


def test_mapped_libraries_show_the_heavy_imports():
    """The check below can fail: a process that imports them has their libraries mapped."""
    code = "import numba, matplotlib, mcap.writer, os, re\nprint(open(f'/proc/{os.getpid()}/maps').read())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert heavy_in(set(re.findall(r"(?:site|dist)-packages/([^/]+)/", out.stdout))) == set(HEAVY)


def test_launched_processes_are_lean(swarm_runner, tmp_path):
    """A 2-robot `proposed` swarm: robots and world map none of them, the recorder only mcap's."""
    p = swarm_runner.start("launch", "--run", swarm_runner.run_id, "--quiet", "--no-files", "--robots", "2",
                           "--map", "random:20x20:seed=3", "--steps", "30", "--algorithm", "proposed",
                           "--record", str(tmp_path / "run.mcap"))
    seen: dict[int, tuple[str, set[str]]] = {}
    deadline = time.monotonic() + 60
    while p.poll() is None and time.monotonic() < deadline:
        for pid, role in swarm_roles(swarm_runner.run_id).items():
            if role in ("robot", "world", "record"):
                packages = mapped_packages(pid)
                if packages is not None:
                    seen.setdefault(pid, (role, set()))[1].update(packages)
        time.sleep(0.05)
    _, stderr = p.communicate(timeout=10)
    assert p.returncode == 0, stderr[-2000:]
    roles = sorted(role for role, _ in seen.values())
    assert roles == ["record", "robot", "robot", "world"], roles
    for pid, (role, packages) in seen.items():
        allowed = {"mcap"} if role == "record" else set()
        assert heavy_in(packages) <= allowed, f"{role} (pid {pid}) has {sorted(heavy_in(packages) - allowed)} mapped"
        if role == "robot":  # signs with libsodium; only who makes or checks certificates loads cryptography
            assert "nacl" in packages and "cryptography" not in packages, sorted(packages)
