"""One way to write a benchmark's result file under ``bench/results/``.

Every figure the README and docs/ quote comes from a JSON file written here by the bench
script that measured it. The file carries where and when it was measured (commit, date, host
load, cores), so a figure can always be traced to a run. The figures cite their source with an
HTML comment right after the number, ``0.7 mm <!--r:FILE:KEY-->`` (FILE relative to
``bench/results/``, KEY a dot path into the JSON, list items by index); the figure test
(tests/test_readme_figures.py, over README.md and docs/*.md) checks each cited number against
its file.

    from results_io import write_result
    write_result("sim_speed", {"numpy_batched": {"drone_steps_per_s": 1.37e6}})
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def commit(*paths: str) -> str:
    """The short commit of HEAD, ``+dirty`` when a tracked file (under ``paths``, default any
    but the results themselves, which a bench run rewrites) differs from it; ``unknown``
    outside a git checkout."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=RESULTS.parent,
            capture_output=True,
            text=True,
            timeout=10,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    sha = out.stdout.strip() or "unknown"
    where = paths or (".", ":(exclude)bench/results")
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no", "--", *where],
        cwd=RESULTS.parent,
        capture_output=True,
        text=True,
        timeout=10,
    ).stdout.strip()
    return sha + ("+dirty" if dirty else "")


def run_meta(load_before: tuple[float, float, float] | None = None) -> dict[str, Any]:
    """Where and when a measurement ran: commit, UTC date, host load (1/5/15 min), cores."""
    return {
        "commit": commit(),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "loadavg_before": list(load_before) if load_before else None,
        "loadavg_after": list(os.getloadavg()),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "command": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
    }


def write_result(
    name: str,
    data: dict[str, Any],
    load_before: tuple[float, float, float] | None = None,
) -> Path:
    """Write ``bench/results/NAME.json`` = ``{"meta": run_meta(), **data}``; returns the path."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.json"
    payload = {"meta": run_meta(load_before), **data}
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=False) + "\n")
    tmp.replace(path)
    return path


def read_result(name: str) -> dict[str, Any]:
    """The parsed ``bench/results/NAME.json``."""
    return json.loads((RESULTS / f"{name}.json").read_text())
