"""Shared fixtures: every test runs with its own policies/ and flight_logs/ folders."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def tmp_policies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty ``policies/`` root for tests that write versions."""
    root = tmp_path / "policies"
    root.mkdir()
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    return root
