"""tools.identity: the 48 fixed runs still decide as on file, and a changed decision is caught."""

from __future__ import annotations

import json

from tools import identity


def test_every_fixed_run_decides_as_on_file(capsys):
    assert identity.main([]) == 0, capsys.readouterr().out
    out = capsys.readouterr().out
    assert "DIFFERS" not in out


def test_a_changed_run_is_reported(tmp_path, monkeypatch, capsys):
    known = json.loads(identity.HASHES.read_text())
    name = identity.cases()[0].name
    tampered = tmp_path / "identity.json"
    tampered.write_text(json.dumps({**known, name: "0" * 64}))
    monkeypatch.setattr(identity, "HASHES", tampered)
    assert identity.main(["--only", identity.cases()[0].algorithm]) == 1
    assert f"DIFFERS  {name}" in capsys.readouterr().out


def test_every_algorithm_and_budget_mode_is_in_the_set():
    cases = identity.cases()
    assert {c.algorithm for c in cases} == set(identity.ALGORITHMS)
    assert any(c.algorithm == "binswarm" and c.steps is not None for c in cases)  # a short budget
    assert len({c.name for c in cases}) == len(cases) == len(json.loads(identity.HASHES.read_text()))
