"""Train the low-level hover approaches (``pure-rl`` motor commands, ``rates`` thrust and body
rates through the firmware's PID rate loop) with their ``fast`` preset and judge them.

Each trains through ``cfrl train hover``'s job (torch PPO on the batched numpy kernel, 300 s
wall-time cap) into a scratch registry; the row gives the timesteps, the training wall time,
where it went (env stepping, gradient steps, evaluations), the host load, the learning curve
and the evaluation from the origin, from [3, 3, 3] and from every held-out start.  With
``--ship`` a version that met the target (< 5 cm from the origin, < 10 cm from [3, 3, 3] and
every held-out start, no crash) within 300 s is written under ``policies/hover/`` through the
registry's writer.  Writes ``bench/results/hover_lowlevel.json``.

With ``--model NAME [--randomize]`` the policies train on that model with its identified
effects (``cfrl train hover --model``; with ``--randomize`` a fresh population member every
episode), the evaluation flies the model itself, and the row adds the manifest's
evaluation across ``--members`` randomised members (median and worst 10 % per start, the
unstable fraction, the fraction of members the approach cannot hold in the air at all);
written to ``bench/results/hover_lowlevel_<approach>_<model>[_randomized].json``.

    .venv/bin/python bench/hover_lowlevel.py --ship
    .venv/bin/python bench/hover_lowlevel.py --approaches rates --model nanobench-cf21-id --randomize
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from results_io import write_result  # noqa: E402

from cfrl.rl.common.artifact import MANIFEST  # noqa: E402
from cfrl.rl.common.registry import resolve, write_version  # noqa: E402
from cfrl.services.hover import train_hover_job  # noqa: E402

WALL_LIMIT_S = 300.0
"""The issue's training budget, s."""


def ship(version_dir: Path) -> str:
    """Write a scratch version as the next shipped ``policies/hover/vN`` (re-hashed, re-id'd
    by the registry's writer)."""
    manifest = json.loads((version_dir / MANIFEST).read_text())
    files: dict[str, bytes | Path] = {rel: version_dir / rel for rel in manifest["files"]}
    for key in ("kind", "version", "files", "id"):
        manifest.pop(key, None)
    return write_version("hover", files, manifest).name


def _population_row(pe: dict[str, Any] | None) -> dict[str, Any] | None:
    """The manifest's population evaluation without its per-member lists' bulk: per start the
    medians, worst 10 %, unstable fractions and the nominal member; the members' final
    distances and hover headroom kept (20 numbers each)."""
    if pe is None:
        return None
    keep = ("model", "members", "seed", "randomized", "steps", "unstable_above_m", "hover_pwm",
            "unstable_fraction", "cannot_hover_fraction", "members_hover_headroom")
    return {**{k: pe.get(k) for k in keep}, "results": pe["results"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--approaches", nargs="+", default=["pure-rl", "rates"], choices=["pure-rl", "rates"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ship", action="store_true")
    ap.add_argument("--max-wall-s", type=float, default=None,
                    help="raise the preset's 280 s wall cap (a loaded host; recorded in the manifest)")
    ap.add_argument("--model", default=None, help="train on this named model with its effects")
    ap.add_argument("--randomize", action="store_true", help="with --model: a fresh member per episode")
    ap.add_argument("--members", type=int, default=None, help="with --model: members evaluated (20)")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="cfrl-lowlevel-") as tmp:
        for approach in args.approaches:
            load0 = os.getloadavg()
            over = {"max_wall_s": args.max_wall_s} if args.max_wall_s else None
            s = train_hover_job(approach=approach, config="fast", seed=args.seed, root=Path(tmp),
                                overrides=over, model=args.model, randomize=args.randomize,
                                members=args.members)
            v = resolve("hover", s["version"], Path(tmp))
            m = v.manifest
            ev = m["evaluation"]
            met = bool(ev["converged"])
            in_time = m["wall_time_s"] <= WALL_LIMIT_S
            row = {
                "approach": approach, "preset": "fast", "seed": args.seed, "trainer": m["trainer"],
                "timesteps": m["timesteps"], "training_wall_s": m["wall_time_s"],
                "wall_time_by_part_s": m["wall_time_by_part_s"], "host": m["host"],
                "loadavg_before": list(load0), "loadavg_after": list(os.getloadavg()),
                "converged": met, "within_300_s": in_time,
                "cpu_s": m["wall_time_by_part_s"].get("cpu_s"),
                "weights_from_timestep": m["weights_from_timestep"],
                "origin": ev["origin"], "report_unseen": ev["report_unseen"],
                "heldout_final_distance_max_m": ev["heldout_final_distance_max_m"],
                "heldout_final_distance_mean_m": ev["heldout_final_distance_mean_m"],
                "heldout_mean_distance_10s_m": ev["heldout_mean_distance_10s_m"],
                "heldout_crashed": ev["heldout_crashed"], "heldout": ev["heldout"],
                "curve": (v.path / "learning_curve.csv").read_text().splitlines(),
                "shipped_as": None,
                "hover_pwm": m["policy"]["hover_pwm"],
                "sim_model": m.get("sim_model"),
                "evaluation_flown_on": ev.get("flown_on", "cf2x"),
                "population": _population_row(m.get("population_evaluation")),
            }
            if args.ship and met:
                row["shipped_as"] = ship(v.path)
            rows.append(row)
            print(f"{approach}: {row['timesteps']} steps, {row['training_wall_s']:.0f} s, origin "
                  f"{100 * ev['origin']['final_distance_m']:.1f} cm, [3,3,3] "
                  f"{100 * ev['report_unseen']['final_distance_m']:.1f} cm, held-out max "
                  f"{100 * ev['heldout_final_distance_max_m']:.1f} cm, converged {met}, shipped "
                  f"{row['shipped_as']}", file=sys.stderr, flush=True)
    name = "hover_lowlevel" + ("" if len(args.approaches) > 1 else "_" + args.approaches[0])
    if args.model:
        name += "_" + args.model.replace("-", "_") + ("_randomized" if args.randomize else "")
    name += "" if args.seed == 0 else f"_seed{args.seed}"  # other seeds beside the shipped one
    print(write_result(name, {"wall_limit_s": WALL_LIMIT_S, "rows": rows}, load_before))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
