"""The report's robustness study rerun on the shipped hover policies.

The report trained its closed-loop hover policy once without disturbances and once under a
random step disturbance whose axis switched every few iterations (X, Z, XYZ), then swept a
constant wind along X, Z and XYZ at growing magnitudes and compared the expected reward per
step: the policy trained without disturbance was as robust or more, and a wind along Z hurt
most.  This script:

1. takes the latest shipped closed-loop policy trained without disturbance (``--baseline``);
2. takes the latest shipped one trained with a disturbance (``--counterpart``), or, if none
   is shipped, trains one with the baseline's preset and seed under the switching schedule
   (``--magnitude``, ``--switch-every``) and ships it as the next ``policies/hover/vN`` if
   it converges (it is evaluated either way, and said so); should no calm policy be shipped
   yet, one is trained here with the fast preset, evaluated and not shipped;
3. sweeps both (``cfrl robustness``'s job) and writes the figure and the rows
   (``bench/results/robustness.png`` / ``.json``), prints the table, and states per axis
   which policy did better and which axis hurt most, computed from the rows.

    .venv/bin/python bench/robustness.py
    .venv/bin/python bench/robustness.py --magnitudes 0:0.1:0.02 --episodes 2 --no-train
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.rl.common.artifact import MANIFEST
from cfrl.rl.common.registry import list_versions, policies_root, resolve, write_version
from cfrl.rl.hover.wind import TrainingWind
from cfrl.services.robustness import robustness_job

sys.path.insert(0, str(Path(__file__).resolve().parent))
from results_io import RESULTS, run_meta, write_result  # noqa: E402

OUT = RESULTS


def _closed_loop(root: Path, disturbed: bool) -> str | None:
    """The latest shipped closed-loop hover version trained with (or without) a disturbance."""
    found = None
    for name in list_versions("hover", root):
        m = resolve("hover", name, root).manifest
        if m.get("approach") != "closed-loop":
            continue
        has = bool(m.get("disturbance")) or bool(m.get("config", {}).get("env", {}).get("disturbance"))
        if has == disturbed:
            found = name
    return found


def _ship(tmp_version: Path, root: Path) -> str:
    """Write a converged candidate from a scratch folder as the next shipped version."""
    m = json.loads((tmp_version / MANIFEST).read_text())
    files = {rel: tmp_version / rel for rel in m.pop("files")}
    for key in ("kind", "version"):
        m.pop(key, None)
    return write_version("hover", files, m, root=root).name


def _train(wind: TrainingWind | None, config: str, seed: int, scratch: Path) -> dict[str, Any]:
    from cfrl.services.hover import train_hover_job

    what = wind.cli_flags() if wind else "no disturbance"
    print(f"training closed-loop {config}, seed {seed}, {what}", file=sys.stderr, flush=True)
    return train_hover_job(approach="closed-loop", config=config, seed=seed, root=scratch, disturbance=wind)


def _findings(rows: list[dict[str, Any]], base: str, other: str) -> list[str]:
    """Plain statements computed from the rows: per axis, which policy has the better mean
    reward per step over the magnitudes ("similar" unless the gap, paired by magnitude,
    exceeds twice its standard error), and how each axis changes the reward from the weakest
    to the strongest wind."""
    out = []
    axes = list(dict.fromkeys(r["axis"] for r in rows))
    change: dict[str, float] = {}
    for axis in axes:
        mine = {p: [r for r in rows if r["axis"] == axis and r["policy"] == p] for p in (base, other)}
        mean = {p: float(np.mean([r["reward_per_step"] for r in mine[p]])) for p in mine}
        # paired by magnitude (same starts, same wind): the gap's standard error across them
        by_mag = {p: {r["magnitude_n"]: r["reward_per_step"] for r in mine[p]} for p in mine}
        gaps = np.array([by_mag[base][m] - by_mag[other][m] for m in by_mag[base]])
        gap = float(gaps.mean())
        se = float(gaps.std(ddof=1) / np.sqrt(len(gaps))) if len(gaps) > 1 else float("nan")
        verdict = ("similar" if not abs(gap) > 2 * se else f"{base if gap > 0 else other} better")
        out.append(f"{axis}: mean reward/step {base} {mean[base]:.4f}, {other} {mean[other]:.4f} "
                   f"(gap {gap:+.4f} ± {se:.4f} over {len(gaps)} magnitudes) -> {verdict}")
        for p in (base, other):
            by_m = sorted(mine[p], key=lambda r: abs(r["magnitude_n"]))
            change[f"{p} {axis}"] = by_m[-1]["reward_per_step"] - by_m[0]["reward_per_step"]
    for p in (base, other):
        mine_c = {k.rsplit(" ", 1)[1]: v for k, v in change.items() if k.startswith(p + " ")}
        worst = min(mine_c, key=lambda a: mine_c[a])
        tail = (f"{worst} hurts most" if mine_c[worst] < 0
                else f"no axis lowers the reward; {worst} gains least")
        out.append(f"{p}: reward/step change from the weakest to the strongest wind: "
                   + ", ".join(f"{a} {d:+.4f}" for a, d in mine_c.items()) + f" -> {tail}")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="policy trained without disturbance (default: latest shipped)")
    ap.add_argument("--counterpart", help="policy trained with disturbance (default: latest shipped, "
                    "else train one)")
    ap.add_argument("--no-train", action="store_true", help="never train a counterpart")
    ap.add_argument("--magnitude", type=float, default=0.02, help="training wind, N")
    ap.add_argument("--switch-every", type=int, default=50, help="training axis switch, control steps")
    ap.add_argument("--axes", default="x,z,xyz")
    ap.add_argument("--magnitudes", default="0:0.1:0.01")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0, help="training seed when no calm policy is shipped")
    ap.add_argument("--plot", type=Path, default=OUT / "robustness.png")
    ap.add_argument("--record", type=Path, default=OUT / "robustness.json", help="rows and provenance (JSON)")
    args = ap.parse_args(argv)
    root = policies_root()
    load_before = os.getloadavg()
    scratch = Path(tempfile.mkdtemp(prefix="cfrl-robustness-"))
    trained: dict[str, dict[str, Any]] = {}
    shipped = {"baseline": True, "counterpart": True}
    try:
        base = args.baseline or _closed_loop(root, disturbed=False)
        if base is None:
            # shipping the calm policy is the hover policy's job, not this study's: train one
            # here with the fast preset so the study can still be run, and say so
            s = _train(None, "fast", args.seed, scratch / "baseline")
            trained["baseline"], shipped["baseline"], base = s, False, s["path"]
        base_manifest = resolve("hover", base, root).manifest
        other = args.counterpart or _closed_loop(root, disturbed=True)
        if other is None:
            if args.no_train:
                print("no shipped disturbance-trained policy and --no-train", file=sys.stderr)
                return 2
            wind = TrainingWind(magnitude_n=args.magnitude, axes=("x", "z", "xyz"),
                                switch_every=args.switch_every)
            s = _train(wind, base_manifest["config"]["train"]["name"], int(base_manifest["seed"]),
                       scratch / "counterpart")
            trained["counterpart"] = s
            # shipped only beside a shipped calm policy: the study is about shipped policies,
            # and a first version must not be taken before the hover policy's own v1
            if s["converged"] and shipped["baseline"]:
                other = _ship(Path(s["path"]), root)
                print(f"converged: shipped as hover/{other}", file=sys.stderr)
            else:
                other, shipped["counterpart"] = s["path"], False
                print("not shipped: evaluated from the scratch folder", file=sys.stderr)
        labels = [f"calm {Path(base).name}", f"wind {Path(other).name}"]
        res = robustness_job([base, other], axes=args.axes, magnitudes=args.magnitudes,
                             episodes=args.episodes, plot=args.plot, workers=args.workers, root=root,
                             labels=labels)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    s = res.summary
    labels = [p["policy"] for p in s["policies"]]
    rows = s["results"]
    record = {"command": " ".join(["bench/robustness.py", *(argv if argv is not None else sys.argv[1:])]),
              "policies": s["policies"], "sweep": s["sweep"], "wall_time_s": s["wall_time_s"],
              "executor": s["executor"], "workers": s["workers"], "loadavg_before": load_before,
              "loadavg_after": os.getloadavg(), "cpus": os.cpu_count(), "shipped": shipped,
              "trained_here": {role: {k: t[k] for k in ("version", "timesteps", "wall_time_s", "converged",
                                                        "training_converged", "disturbance", "evaluation")}
                               for role, t in trained.items()},
              "results": rows, "findings": _findings(rows, labels[0], labels[1])}
    if args.record.resolve().parent == RESULTS.resolve():
        write_result(args.record.stem, record, load_before)
    else:
        args.record.parent.mkdir(parents=True, exist_ok=True)
        args.record.write_text(json.dumps({"meta": run_meta(load_before), **record}, indent=2) + "\n")
    head = ["axis", "force [N]"] + [f"{p} {c}" for p in labels for c in ("reward/step", "final [cm]")]
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    cells: dict[tuple[str, float], dict[str, dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["axis"], r["magnitude_n"]), {})[r["policy"]] = r
    for (axis, mag), by in cells.items():
        print(" | ".join([axis, f"{mag:g}"] + [
            f"{by[p]['reward_per_step']:.4f} | {100 * by[p]['final_distance_m']:.1f}" for p in labels]))
    print()
    for line in record["findings"]:
        print(line)
    print(f"\n{s['points']} points in {s['wall_time_s']:.1f} s ({s['executor']}, {s['workers']} workers); "
          f"load average before {load_before[0]:.2f}, after {record['loadavg_after'][0]:.2f} "
          f"on {os.cpu_count()} CPUs; plot {args.plot}, rows {args.record}")
    why = {"baseline": "no calm policy is shipped",
           "counterpart": "it did not converge" if trained.get("counterpart", {}).get("converged") is False
           else "the calm policy is not shipped"}
    for role, ok in shipped.items():
        if not ok:
            print(f"note: the {role} was trained here and not shipped ({why[role]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
