"""Writes ``bench/results/suite_under_load.json`` for ``bench/suite_under_load.sh``.

Each run: wall time (s), exit code, pytest's counts (from its last summary line), the names
of the failed tests, and the late/skipped ms summed over every simulated drone the run powered
on (one JSON line each in the run's CFRL_SIM_LATENESS_LOG file).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from results_io import write_result

_COUNT = re.compile(r"(\d+) (passed|failed|skipped|deselected|errors?|xfailed|xpassed)")


def pytest_counts(log: str) -> dict[str, int]:
    """Counts from pytest's final ``N passed, M failed … in T s`` line."""
    lines = [ln for ln in log.splitlines() if re.search(r"\b(passed|failed|error)", ln)
             and " in " in ln]
    counts = {"passed": 0, "failed": 0, "skipped": 0, "errors": 0, "deselected": 0}
    if lines:
        for n, what in _COUNT.findall(lines[-1]):
            counts["errors" if what.startswith("error") else what] = int(n)
    return counts


def lateness(path: Path) -> dict[str, int]:
    rows = [json.loads(ln) for ln in path.read_text().splitlines() if ln.strip()] \
        if path.exists() else []
    return {"drones": len(rows), "late_ms": sum(r["late_ms"] for r in rows),
            "late_ms_max": max((r["late_ms_max"] for r in rows), default=0),
            "skipped_ms": sum(r["skipped_ms"] for r in rows),
            "firmware_errors": sum(r["errors"] for r in rows)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--commit", required=True)
    ap.add_argument("--source", required=True)
    ap.add_argument("--install-s", type=float, required=True)
    ap.add_argument("--install-rc", type=int, required=True)
    ap.add_argument("--load-before", default="", help="1/5/15-min load when the script began")
    ap.add_argument("--note", default="", help="what the operator should know about these runs")
    ap.add_argument("--busy-loops", type=int, required=True)
    ap.add_argument("--planned", type=int, default=3, help="runs the script was asked for")
    ap.add_argument("--name", default="suite_under_load",
                    help="result name (bench/results/NAME.json), beside the recorded runs")
    ap.add_argument("records", nargs="*", help="run rc wall log lateness load, repeated")
    a = ap.parse_args()
    runs = []
    r = a.records
    for i in range(0, len(r), 6):
        run, rc, wall, log, lat, load = r[i:i + 6]
        text = Path(log).read_text(errors="replace")
        failed = re.findall(r"^FAILED (\S+)", text, flags=re.M)
        runs.append({"run": int(run), "rc": int(rc), "passed_run": int(rc) == 0,
                     "wall_s": float(wall), "counts": pytest_counts(text), "failed": failed,
                     "loadavg_after": [float(x) for x in load.split()],
                     "sim_clock": lateness(Path(lat))})
    data = {"source": a.source, "tested_commit": a.commit, "busy_loops": a.busy_loops,
            "venv_install_s": a.install_s, "venv_install_rc": a.install_rc,
            "runs": runs, "passes": sum(x["passed_run"] for x in runs), "of": len(runs),
            "planned": a.planned, "note": a.note,
            "wall_s_max": max((x["wall_s"] for x in runs), default=None),
            "late_ms_total": sum(x["sim_clock"]["late_ms"] for x in runs),
            "skipped_ms_total": sum(x["sim_clock"]["skipped_ms"] for x in runs)}
    load = tuple(float(x) for x in a.load_before.split()) or None
    path = write_result(a.name, data, load_before=load)  # type: ignore[arg-type]
    print(f"written: {path} ({data['passes']}/{data['of']} passed)")


if __name__ == "__main__":
    main()
