"""The lab workflow timed on the shared real flights: ``scripts/lab_workflow.sh`` end to end
(calibrate → trim → tune → train a closed-loop hover policy → fly the helix and the policy
on ``sim://?model=…``) on a fresh policies folder, every step's wall time and figure recorded
with the flights' names and sha256.  Arguments go to the script (``--rates`` adds the rates
policy; the result records them).

    .venv/bin/python bench/lab_workflow.py            # writes bench/results/lab_workflow.json

The issue's bar: the whole workflow in at most 15 minutes on 2 cores.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results_io import write_result

ROOT = Path(__file__).resolve().parents[1]
BAR_S = 15 * 60.0


def main() -> int:
    load = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="cfrl-lab-bench-") as work:
        env = {**os.environ, "CFRL_POLICIES": work}
        t0 = time.perf_counter()
        proc = subprocess.run(["bash", str(ROOT / "scripts" / "lab_workflow.sh"), *sys.argv[1:]],
                              cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    out = proc.stdout
    sys.stdout.write(out)
    sys.stderr.write(proc.stderr[-4000:])
    steps, figures = {}, {}
    lines = out.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^step (\S+) ([0-9.]+) s$", line)
        if m:
            steps[m.group(1)] = float(m.group(2))
            if i + 1 < len(lines) and lines[i + 1].startswith("  "):
                figures[m.group(1)] = lines[i + 1].strip()
    flights = [{"flight": m.group(1), "sha256": m.group(2)}
               for m in (re.match(r"^flight (\S+) sha256 ([0-9a-f]{64})$", x) for x in lines) if m]
    err = proc.stderr.strip().splitlines()
    result = {"script_args": sys.argv[1:], "exit_code": proc.returncode, "wall_s": wall,
              "within_15_min": proc.returncode == 0 and wall <= BAR_S, "steps_s": steps,
              "figures": figures, "flights": flights,
              "error": err[-1] if proc.returncode and err else None}
    write_result("lab_workflow", result, load)
    verdict = "within" if result["within_15_min"] else "NOT within"
    print(f"lab workflow: exit {proc.returncode}, {wall:.0f} s ({verdict} 15 min)")
    return proc.returncode


if __name__ == "__main__":
    raise SystemExit(main())
