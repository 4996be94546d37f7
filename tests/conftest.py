"""Shared fixtures: every test runs with its own policies/ and flight_logs/ folders."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# cfrl pins numpy's and torch's maths dispatch when it is imported before them
# (cfrl/maths_pin.py), as the cfrl command imports it; test modules import numpy first, so
# without this an AVX-512 host tests kernels the tool never runs (the simulated firmware's
# plain floats then part from the batched arrays in the last bit)
import cfrl  # noqa: E402, F401, I001

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def tmp_policies(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """An empty ``policies/`` root for tests that write versions."""
    root = tmp_path / "policies"
    root.mkdir()
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    return root
