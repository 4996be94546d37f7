"""The lab's airframe end to end: the shipped gain sets and hover policies for the calibrated
Crazyflie 2.1 (``nanobench-cf21-fwcal``) flown through the real CLI and cflib on
``sim://?deck=lighthouse&model=nanobench-cf21-fwcal``, judged on the issue-24 bars:

- ``cfrl fly helix`` with the set tuned for the model (and the firmware set plus the model's
  feed-forward): RMSE per axis (estimate and ground truth), the bar 1 cm on every axis; with
  the firmware's own set: the stalled take-off's one line;
- ``cfrl hover`` with the closed-loop and the rates versions for the model: final distance,
  the bar 5 cm; and ``cfrl eval hover --model … --randomize --members 100``: the unstable
  fraction, the bar 5 %;
- ``cfrl hover --policy v1`` (the CF2X's policy) on that drone: refused with one line.

Each flight records the simulated drone's own lateness (a starved host skips ticks, and the
figures then describe the host as much as the drone).

    .venv/bin/python bench/cf21_end_to_end.py --tuned v5 --trimmed v4 --closed-loop v9 --rates v10
    .venv/bin/python bench/cf21_end_to_end.py --population-only v9 v10   # no real-time flight
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path
from typing import Any

from results_io import write_result

ROOT = Path(__file__).resolve().parents[1]
MODEL = "nanobench-cf21-fwcal"
URI = f"sim://?deck=lighthouse&model={MODEL}"


def cfrl(*args: str, timeout: float = 600.0) -> tuple[int, dict[str, Any] | None, str]:
    """Run the CLI; (exit code, its --json object or None, its last stderr line)."""
    proc = subprocess.run([str(ROOT / ".venv" / "bin" / "cfrl"), *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout)
    out = proc.stdout
    doc = json.loads(out[out.index("{"):]) if "{" in out else None
    err = proc.stderr.strip().splitlines()
    return proc.returncode, doc, err[-1] if err else ""


def helix(gains: str) -> dict[str, Any]:
    code, d, err = cfrl("fly", "helix", "--deck", "lighthouse", "--uri", URI, "--gains", gains,
                        "--max-rmse", "0.01", "--json")
    keep = ("rmse_m", "truth_rmse_m", "max_error_m", "sim_realtime", "verdict", "gains", "gains_sha256")
    return {"exit_code": code, "error": err if code else None,
            **({k: d.get(k) for k in keep} if d else {})}


def hover(policy: str) -> dict[str, Any]:
    code, d, err = cfrl("hover", "--policy", policy, "--uri", URI, "--json")
    keep = ("final_distance_m", "truth_final_distance_m", "time_to_reach_s", "sim_realtime", "verdict",
            "hover_command_pwm", "gains", "trained_on")
    return {"exit_code": code, "error": err if code else None, **({k: d.get(k) for k in keep} if d else {})}


def population(policy: str, members: int) -> dict[str, Any]:
    code, d, err = cfrl("eval", "hover", "--policy", policy, "--model", MODEL, "--randomize",
                        "--members", str(members), "--json", timeout=1800.0)
    if not d:
        return {"exit_code": code, "error": err}
    return {"exit_code": code, **{k: d.get(k) for k in d if k not in ("members_hover_headroom",)}}


def population_only(policies: list[str], members: int) -> None:
    """``--population-only``: the fast simulation's verdicts alone (no flight through the
    real-time ``sim://``, whose figures a starved host would spoil), written to
    ``bench/results/cf21_population.json``."""
    load = os.getloadavg()
    result = {"model": MODEL, "population": {p: population(p, members) for p in policies},
              "evaluation": {p: evaluation(p) for p in policies}}
    path = write_result("cf21_population", result, load)
    print(f"wrote {path}")


def evaluation(policy: str) -> dict[str, Any]:
    """``cfrl eval hover``: a version trained on the model flies the model itself (fast simulation)."""
    code, d, err = cfrl("eval", "hover", "--policy", policy, "--json", timeout=1800.0)
    return {"exit_code": code, "error": err if code else None, **(d or {})}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--population-only", nargs="+", metavar="VERSION", default=None,
                    help="only the population and model evaluations of these versions")
    ap.add_argument("--tuned", help="the gain version tuned for the model")
    ap.add_argument("--trimmed", help="the firmware set with the model's feed-forward")
    ap.add_argument("--closed-loop", dest="closed")
    ap.add_argument("--rates", default=None, help="a rates version for the model")
    ap.add_argument("--members", type=int, default=100)
    a = ap.parse_args()
    if a.population_only:
        population_only(a.population_only, a.members)
        return
    if not (a.tuned and a.trimmed and a.closed):
        ap.error("--tuned, --trimmed and --closed-loop are needed (or --population-only)")
    load = os.getloadavg()
    code, _, line = cfrl("hover", "--policy", "v1", "--uri", URI)
    result: dict[str, Any] = {
        "model": MODEL, "uri": URI,
        "helix": {a.tuned: helix(a.tuned), a.trimmed: helix(a.trimmed), "firmware": helix("firmware")},
        "hover": {p: hover(p) for p in (a.closed, a.rates) if p},
        "cf2x_policy_refused": {"exit_code": code, "line": line},
        "population": {p: population(p, a.members) for p in (a.closed, a.rates) if p},
    }
    path = write_result("cf21_end_to_end", result, load)
    print(json.dumps(result, indent=2)[:6000])
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
