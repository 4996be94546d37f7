"""Fixtures of the CLI tests."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"
"""The artifacts shipped with the repository."""


@pytest.fixture
def shipped(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    """The shipped ``policies/`` as the registry root, a fresh simulator EEPROM, and a working
    folder of the test's own; the policies folder."""
    monkeypatch.setenv("CFRL_POLICIES", str(REPO_POLICIES))
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.chdir(tmp_path)
    return REPO_POLICIES


@pytest.fixture
def printed_json(capsys: pytest.CaptureFixture):
    """A function returning the JSON object a ``--json`` command printed (after any other
    output) since the last call."""

    def read() -> dict:
        out = capsys.readouterr().out
        return json.loads(out[out.index("{"):])

    return read
