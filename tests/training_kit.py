"""What every ``cfrl train hover`` run through the CLI must end with, converged or not."""

from __future__ import annotations

import json
from pathlib import Path

MISSED = "error: {v} was written but did not converge: from its start it"


def assert_written_and_judged(code: int, err: str, policies: Path, version: str = "v1") -> dict:
    """The version is written either way; exit 0 when its final evaluation converged, else exit
    9 with the one line saying so last on stderr (``err``).  Returns the version's manifest."""
    made = json.loads((policies / "hover" / version / "manifest.json").read_text(encoding="utf-8"))
    converged = made["evaluation"]["converged"]
    assert code == (0 if converged else 9), (code, err)
    last = err.strip().splitlines()[-1] if err.strip() else ""
    assert converged or last.startswith(MISSED.format(v=version)), err
    return made
