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
   it converges (it is evaluated either way, and said so);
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

from cfrl.rl.registry import MANIFEST, list_versions, policies_root, resolve, write_version
from cfrl.rl.wind import TrainingWind
from cfrl.services.robustness import robustness_job

OUT = Path(__file__).resolve().parent / "results"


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


def _train_counterpart(baseline: dict[str, Any], wind: TrainingWind, root: Path,
                       scratch: Path) -> tuple[str, bool, dict[str, Any]]:
    from cfrl.services.hover import train_hover_job

    cfg = baseline["config"]["train"]["name"]
    seed = int(baseline["seed"])
    print(f"training a disturbance-trained counterpart: closed-loop {cfg}, seed {seed}, "
          f"{wind.cli_flags()}", file=sys.stderr, flush=True)
    s = train_hover_job(approach="closed-loop", config=cfg, seed=seed, root=scratch, disturbance=wind)
    if s["converged"]:
        name = _ship(Path(s["path"]), root)
        print(f"converged: shipped as hover/{name}", file=sys.stderr)
        return name, True, s
    print("did not converge: evaluated from the scratch folder, not shipped", file=sys.stderr)
    return s["path"], False, s


def _findings(rows: list[dict[str, Any]], base: str, other: str) -> list[str]:
    """Plain statements computed from the rows: per axis, which policy has the better mean
    reward per step over the magnitudes, and how much each axis costs from calm to strongest."""
    out = []
    axes = list(dict.fromkeys(r["axis"] for r in rows))
    drop: dict[str, float] = {}
    for axis in axes:
        mean = {p: float(np.mean([r["reward_per_step"] for r in rows
                                  if r["axis"] == axis and r["policy"] == p])) for p in (base, other)}
        better = base if mean[base] >= mean[other] else other
        out.append(f"{axis}: mean reward/step {base} {mean[base]:.4f}, {other} {mean[other]:.4f} "
                   f"-> {better} better")
        mine = sorted((r for r in rows if r["axis"] == axis and r["policy"] == base),
                      key=lambda r: r["magnitude_n"])
        drop[axis] = mine[-1]["reward_per_step"] - mine[0]["reward_per_step"]
    worst = min(drop, key=lambda a: drop[a])
    out.append("reward/step change of " + base + " from the weakest to the strongest wind: "
               + ", ".join(f"{a} {d:+.4f}" for a, d in drop.items()) + f" -> {worst} hurts most")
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
    ap.add_argument("--plot", type=Path, default=OUT / "robustness.png")
    args = ap.parse_args(argv)
    root = policies_root()
    load_before = os.getloadavg()
    base = args.baseline or _closed_loop(root, disturbed=False)
    if base is None:
        print(f"no shipped closed-loop hover policy trained without disturbance under {root}",
              file=sys.stderr)
        return 2
    base_manifest = resolve("hover", base, root).manifest
    other = args.counterpart or _closed_loop(root, disturbed=True)
    trained: dict[str, Any] | None = None
    shipped = True
    scratch = Path(tempfile.mkdtemp(prefix="cfrl-robustness-"))
    try:
        if other is None:
            if args.no_train:
                print("no shipped disturbance-trained policy and --no-train", file=sys.stderr)
                return 2
            wind = TrainingWind(magnitude_n=args.magnitude, axes=("x", "z", "xyz"),
                                switch_every=args.switch_every).validated()
            other, shipped, trained = _train_counterpart(base_manifest, wind, root, scratch)
        res = robustness_job([base, other], axes=args.axes, magnitudes=args.magnitudes,
                             episodes=args.episodes, plot=args.plot, workers=args.workers, root=root)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    s = res.summary
    labels = [p["policy"] for p in s["policies"]]
    rows = s["results"]
    OUT.mkdir(parents=True, exist_ok=True)
    record = {"command": " ".join(["bench/robustness.py", *(argv if argv is not None else sys.argv[1:])]),
              "policies": s["policies"], "sweep": s["sweep"], "wall_time_s": s["wall_time_s"],
              "executor": s["executor"], "workers": s["workers"], "loadavg_before": load_before,
              "loadavg_after": os.getloadavg(), "cpus": os.cpu_count(), "counterpart_shipped": shipped,
              "counterpart_training": None if trained is None else {
                  k: trained[k] for k in ("version", "timesteps", "wall_time_s", "converged",
                                          "training_converged", "evaluation")},
              "results": rows, "findings": _findings(rows, labels[0], labels[1])}
    (OUT / "robustness.json").write_text(json.dumps(record, indent=2) + "\n")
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
          f"on {os.cpu_count()} CPUs; plot {args.plot}")
    if not shipped:
        print(f"note: the disturbance-trained policy did not converge and was not shipped ({other})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
