"""Learning speed: every learning job for five seeds, beside a baseline, in one run.

Each job runs as a user runs it: the ``cfrl`` CLI in a fresh process with ``--json``, on a
scratch policies folder holding a copy of the calibrated models and gain sets. It runs once
at this checkout and once at the baseline commit. The baseline's ``cfrl/`` is unpacked with
``git archive`` into a temporary folder that goes first on ``PYTHONPATH``, so the same venv
runs the older code. Seeds alternate, baseline then current, so both meet the same host load.

Per seed it records:

- ``wall_s``: the process's wall time from start to exit (imports, training, evaluation,
  writing the version);
- ``cpu_s``: the process's CPU seconds;
- the timesteps;
- ``train_s_to_threshold``: the training wall time (s, the training's own clock) at the first
  learning-curve evaluation within the threshold under the full curriculum; None if none was;
- the quality. For hover jobs that is the final distance from the preset's start
  (``final_distance_m``), the worst held-out final distance and crashes, and whether both are
  within ``THRESHOLD_M``. For tune it is the tuned set's 3D helix RMSE, m.

A job's summary gives the medians, the seeds within the threshold, and the baseline's median
wall time over the current one. Writes ``bench/results/learning_speed.json`` after every run
(``complete`` false until the last), so an interrupted bench keeps what it measured.

    .venv/bin/python bench/learning_speed.py
    .venv/bin/python bench/learning_speed.py --jobs pure-rl rates --seeds 0 1 --baseline b7eb67f
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import commit, write_result  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
THRESHOLD_M = 0.05
"""The issue's bar: final distance from the training start and every held-out start, m."""
DEFAULT_BASELINE = "b7eb67f"
"""main before issue 30's learning-speed work: the previous versions' recipes."""
JOBS: dict[str, list[str]] = {
    "pure-rl": ["train", "hover", "--approach", "pure-rl", "--config", "fast"],
    "rates": ["train", "hover", "--approach", "rates", "--config", "fast"],
    "closed-loop": ["train", "hover", "--approach", "closed-loop", "--config", "fast"],
    "tune": ["tune", "--sim", "--config", "report"],
}
TIMEOUT_S = 1800.0


def unpack(commit: str, into: Path) -> Path:
    """``cfrl/`` at ``commit`` unpacked under ``into`` (the folder to put on PYTHONPATH)."""
    arc = subprocess.run(["git", "archive", commit, "cfrl"], cwd=REPO, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(into)], input=arc.stdout, check=True)
    return into


def scratch_policies() -> Path:
    """A scratch policies folder with the repo's models, gain sets and pins."""
    root = Path(tempfile.mkdtemp(prefix="cfrl-speed-"))
    for name in ("models", "gains"):
        shutil.copytree(REPO / "policies" / name, root / name)
    if (REPO / "policies" / "pins.json").is_file():
        shutil.copy(REPO / "policies" / "pins.json", root / "pins.json")
    (root / "hover").mkdir()
    return root


def _float(v: str) -> float:
    try:
        return float(v)
    except ValueError:
        return math.nan


def train_s_to_threshold(curve: Path) -> float | None:
    """Training wall time (s) at the first evaluation row within the threshold, under the full
    curriculum where the curve records one; None if no row is."""
    if not curve.is_file():
        return None
    with curve.open(newline="") as f:
        for row in csv.DictReader(f):
            if "curriculum" in row and _float(row["curriculum"]) < 1.0:
                continue
            if _float(row.get("eval_final_distance_max_m", "nan")) < THRESHOLD_M:
                return _float(row["wall_s"])
    return None


def hover_quality(summary: dict[str, Any]) -> dict[str, Any]:
    """Final distances (m) of a ``train hover --json`` summary: origin, held-out worst, crashes."""
    ev = summary["evaluation"]
    origin, heldout = ev[0], ev[2:]
    crashed = sum(bool(e.get("crashed")) for e in [origin, *heldout])
    worst = max((e["final_distance_m"] for e in heldout), default=math.nan)
    # a summary without held-out starts (closed-loop lists the origin and [3, 3, 3] only)
    # cannot be judged on them: no verdict rather than a failed one
    within = None if not heldout else bool(
        not crashed and origin["final_distance_m"] < THRESHOLD_M and worst < THRESHOLD_M)
    return {"final_distance_m": origin["final_distance_m"], "heldout_final_distance_max_m": worst,
            "crashed": crashed, "within_threshold": within,
            "stop_rule_met": summary.get("training_converged"),
            "train_wall_s": summary.get("wall_time_s")}


def tune_quality(summary: dict[str, Any]) -> dict[str, Any]:
    """The tuned set's 3D helix RMSE, m (from the version's report)."""
    rep = json.loads((Path(summary["path"]) / "report.json").read_text())
    return {"helix_rmse_3d_m": rep["helix_rmse_3d_m"]["tuned"],
            "default_helix_rmse_3d_m": rep["helix_rmse_3d_m"]["default"],
            "train_wall_s": summary.get("train_wall_s")}


def run_one(job: str, seed: int, pythonpath: Path | None, keep: Path | None = None) -> dict[str, Any]:
    """One job, one seed, in a fresh process; its row (``keep``: copy the version made there)."""
    root = scratch_policies()
    env = dict(os.environ, CFRL_POLICIES=str(root))
    if pythonpath is not None:
        env["PYTHONPATH"] = str(pythonpath)
    cmd = [sys.executable, "-m", "cfrl.cli.main", *JOBS[job], "--seed", str(seed), "--json"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                          timeout=TIMEOUT_S, cwd=root)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    row: dict[str, Any] = {"seed": seed, "wall_s": round(wall, 2),
                           "cpu_s": round(after.ru_utime + after.ru_stime
                                          - before.ru_utime - before.ru_stime, 2),
                           "load_1min_before": round(load, 2), "exit_code": proc.returncode}
    try:
        if proc.returncode != 0 or "{" not in proc.stdout:
            row["error"] = "the command failed"
            return row
        s = json.loads(proc.stdout[proc.stdout.index("{"):])
        row["timesteps"] = s.get("timesteps")
        if job == "tune":
            row.update(tune_quality(s))
        else:
            row.update(hover_quality(s))
            row["train_s_to_threshold"] = train_s_to_threshold(Path(s["path"]) / "learning_curve.csv")
        if keep is not None:
            shutil.copytree(s["path"], keep / f"{job}-seed{seed}", dirs_exist_ok=True)
        return row
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    vals = [r[key] for r in rows if isinstance(r.get(key), int | float) and math.isfinite(r[key])]
    return round(statistics.median(vals), 3) if vals else None


def summarise(rows: list[dict[str, Any]], job: str) -> dict[str, Any]:
    out = {"median_wall_s": _median(rows, "wall_s"), "median_cpu_s": _median(rows, "cpu_s"),
           "runs": len(rows)}
    if job == "tune":
        out["median_helix_rmse_3d_m"] = _median(rows, "helix_rmse_3d_m")
    else:
        out["median_final_distance_m"] = _median(rows, "final_distance_m")
        out["median_train_s_to_threshold"] = _median(rows, "train_s_to_threshold")
        out["seeds_within_threshold"] = sum(bool(r.get("within_threshold")) for r in rows)
    return out


def host() -> dict[str, Any]:
    """The CPU this ran on (the learners' speed is the CPU's)."""
    model, flags = platform.processor(), []
    try:
        info = Path("/proc/cpuinfo").read_text()
        model = next(ln.split(":", 1)[1].strip() for ln in info.splitlines() if ln.startswith("model name"))
        fam = next(ln.split(":", 1)[1].strip() for ln in info.splitlines() if ln.startswith("cpu family"))
        model += f" (family {fam})"
        have = set(next(ln for ln in info.splitlines() if ln.startswith("flags")).split(":", 1)[1].split())
        flags = sorted(f for f in ("avx2", "fma", "avx512f", "avx512_bf16", "avx_vnni") if f in have)
    except (OSError, StopIteration):
        pass
    return {"cpu": model, "vector_flags": flags, "cores": os.cpu_count()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", nargs="+", default=list(JOBS), choices=list(JOBS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="commit whose recipes are the baseline")
    ap.add_argument("--no-baseline", action="store_true", help="measure this checkout only")
    ap.add_argument("--baseline-seeds", nargs="+", type=int, default=None,
                    help="seeds the baseline runs (default: all of --seeds)")
    ap.add_argument("--name", default="learning_speed", help="result file name (bench/results/NAME.json)")
    ap.add_argument("--update", action="store_true",
                    help="keep the other jobs' entries of an existing result file")
    ap.add_argument("--keep", type=Path, default=None,
                    help="copy each current run's version folder here (JOB-seedS)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    data: dict[str, Any] = {"threshold_m": THRESHOLD_M, "host": host(), "complete": False,
                            "baseline_commit": None if args.no_baseline else args.baseline,
                            "commands": {j: "cfrl " + " ".join(JOBS[j]) + " --seed S" for j in args.jobs},
                            "jobs": {}}
    old_file = REPO / "bench" / "results" / f"{args.name}.json"
    if args.update and old_file.is_file():
        data["jobs"] = {k: v for k, v in json.loads(old_file.read_text())["jobs"].items()
                        if k not in args.jobs}
        data["commands"] = {**json.loads(old_file.read_text()).get("commands", {}), **data["commands"]}
    with tempfile.TemporaryDirectory(prefix="cfrl-baseline-") as tmp:
        base = None if args.no_baseline else unpack(args.baseline, Path(tmp))
        base_seeds = set(args.seeds if args.baseline_seeds is None else args.baseline_seeds)
        for job in args.jobs:
            cur: list[dict[str, Any]] = []
            old: list[dict[str, Any]] = []
            entry: dict[str, Any] = {"measured": {"commit": commit("cfrl"), "date": time.strftime(
                "%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "loadavg_before": list(os.getloadavg())},
                "seeds": cur}
            if base is not None:
                entry["baseline"] = {"commit": args.baseline, "seeds": old}
            data["jobs"][job] = entry
            for seed in args.seeds:
                for rows, path, label in ((old, base, "baseline"), (cur, None, "current")):
                    if label == "baseline" and (base is None or seed not in base_seeds):
                        continue
                    r = run_one(job, seed, path, None if label == "baseline" else args.keep)
                    rows.append(r)
                    print(f"{job} seed {seed} {label}: {json.dumps(r)}", file=sys.stderr, flush=True)
                    entry.update(summarise(cur, job))
                    if base is not None:
                        entry["baseline"].update(summarise(old, job))
                        b, c = entry["baseline"]["median_wall_s"], entry["median_wall_s"]
                        entry["baseline_over_current_wall"] = round(b / c, 3) if b and c else None
                    write_result(args.name, data, load_before)
    data["complete"] = True
    print(write_result(args.name, data, load_before))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
