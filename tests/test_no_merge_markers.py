"""No tracked text file carries an unresolved merge (a conflict in README.md once landed on main
unnoticed: its figures still passed the citation test)."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TEXT = (".py", ".md", ".toml", ".cfg", ".yaml", ".yml", ".json", ".txt", ".sh", ".c", ".h", "Makefile",
        "Dockerfile", "run")


def test_no_tracked_file_has_conflict_markers() -> None:
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True,
                           timeout=60).stdout.split()
    bad = []
    for name in files:
        if not name.endswith(TEXT):
            continue
        path = ROOT / name
        if not path.is_file():
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
            if line.startswith(("<<<<<<< ", ">>>>>>> ")) or line == "<<<<<<<":
                bad.append(f"{name}:{i}")
    assert not bad, f"unresolved merge markers: {bad[:10]}"
