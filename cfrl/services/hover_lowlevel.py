"""Low-level hover jobs: train (``cfrl train hover --approach pure-rl|rates --config fast``),
evaluate, and the evaluation every hover version is judged on (held-out starts included).

Training writes the next ``policies/hover/vN/`` through the registry's writer, as the
position-delta approaches do: weights (safetensors), learning curve (CSV, PNG), 3D
trajectories, and a manifest with both configs, the seed, the training wall time, where the
time went, and the evaluation from the origin, from [3, 3, 3] and from every held-out start.
"""

from __future__ import annotations

import csv
import io
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import ConfigError
from cfrl.rl.common import provenance
from cfrl.rl.common.policy import WEIGHTS_FILE
from cfrl.rl.common.registry import write_version
from cfrl.rl.hover.eval import EpisodeResult
from cfrl.rl.hover.heldout import (
    HELDOUT_STARTS,
    HELDOUT_TOL_M,
    ORIGIN_TOL_M,
    REPORT_UNSEEN_START,
    heldout_array,
)
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig, lowlevel_preset
from cfrl.rl.hover.lowlevel_eval import mean_distance
from cfrl.rl.hover.lowlevel_eval import rollout as lowlevel_rollout
from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy, lowlevel_manifest
from cfrl.rl.hover.lowlevel_population import lowlevel_nominal_rollout, model_hover_pwm, population_simulation
from cfrl.rl.hover.lowlevel_train import train_lowlevel
from cfrl.rl.hover.policy import default_steps, load_any_policy
from cfrl.rl.hover.td3_torch import EvalRollout, LowLevelOutcome, Progress
from cfrl.sim.models import NamedModel, load_named
from cfrl.sim.population import Spread

TRAINERS = {"ppo": "cfrl.rl.hover.ppo_torch (PPO in torch, asymmetric critic)",
            "td3": "cfrl.rl.hover.td3_torch (TD3 in torch, asymmetric critic)"}


def _host_load() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def judge(res: Sequence[EpisodeResult], target: Sequence[float]) -> dict[str, Any]:
    """The issue's verdict on episodes from [origin, [3, 3, 3], *held-out] (in that order):
    < 5 cm from the origin, < 10 cm from [3, 3, 3] and from every held-out start, no crash."""
    origin, unseen, *held = res
    tgt = np.asarray(target, dtype=float)
    ok = (not any(r.crashed for r in res) and origin.final_distance_m < ORIGIN_TOL_M
          and unseen.final_distance_m < HELDOUT_TOL_M
          and all(r.final_distance_m < HELDOUT_TOL_M for r in held))
    return {
        "converged": bool(ok),
        "targets": {"origin_final_distance_m": ORIGIN_TOL_M, "heldout_final_distance_m": HELDOUT_TOL_M},
        "origin": _ep(origin, tgt), "report_unseen": _ep(unseen, tgt),
        "heldout": [_ep(r, tgt) for r in held],
        "heldout_final_distance_max_m": max(r.final_distance_m for r in held),
        "heldout_final_distance_mean_m": float(np.mean([r.final_distance_m for r in held])),
        "heldout_crashed": int(sum(r.crashed for r in held)),
        "heldout_mean_distance_10s_m": float(np.mean([mean_distance(r, tgt) for r in held])),
    }


def _ep(r: EpisodeResult, target: np.ndarray) -> dict[str, Any]:
    return {**r.summary(), "mean_distance_10s_m": mean_distance(r, target)}


def evaluation_starts(start: Sequence[float]) -> np.ndarray:
    """The preset's start, the report's [3, 3, 3], then the held-out starts."""
    return np.vstack([np.asarray(start, dtype=float), REPORT_UNSEEN_START, heldout_array()])


def _curve_csv(rows: list[dict[str, float]]) -> bytes:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue().encode()


def final_evaluation(outcome: LowLevelOutcome, fly: EvalRollout = lowlevel_rollout
                     ) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """The version's evaluation, flown by ``fly`` (default: the env's nominal CF2X)."""
    env, cfg = outcome.env, outcome.train
    res = fly(lambda o: np.clip(outcome.net(o), -1.0, 1.0), env,
              evaluation_starts(env.start), cfg.final_eval_steps, cfg.goal_tol_m)
    ev = {"steps": cfg.final_eval_steps, "arrive_m": cfg.goal_tol_m, **judge(res, env.target),
          "episodes": [r.summary() for r in res[:2]],
          "heldout_starts": [list(s) for s in HELDOUT_STARTS],
          "training_evaluation": [r.summary() for r in outcome.last_eval]}
    return ev, res


def train_lowlevel_job(approach: str, timesteps: int | None = None, seed: int = 0,
                       root: Path | None = None, progress: Progress | None = None,
                       overrides: dict[str, Any] | None = None, named: NamedModel | None = None,
                       randomize: bool = False, members: int = 20, gains: Any = None,
                       max_wall_s: float | None = None) -> dict[str, Any]:
    """Train a ``fast`` low-level policy, evaluate it, write the next hover version.

    With ``named`` the policy trains on that model and its effects
    (:func:`population_simulation`; ``randomize``: a fresh population member each episode),
    its evaluations fly the model itself, and the manifest adds the model (``sim_model``) and
    the policy across ``members`` randomised members (``population_evaluation``).  Without,
    the env flies the report's CF2X with its own randomisation, as before."""
    if seed < 0:
        raise ConfigError("--seed must be >= 0")
    env, cfg = lowlevel_preset(approach, timesteps)
    if overrides:
        changes = dict(overrides)
        env = env.replace(**changes.pop("env", {}))
        cfg = cfg.replace(**changes)
    sim, fly, hover_pwm = None, lowlevel_rollout, None
    if named is not None:
        hover_pwm = model_hover_pwm(approach, named)
        if approach == "rates" and "thrust_headroom" not in (overrides or {}).get("env", {}):
            from cfrl.rl.hover.lowlevel_population import command_ceiling

            # the upper half of the thrust action spans what the ceiling leaves above hover
            env = env.replace(thrust_headroom=round(command_ceiling(approach) / hover_pwm - 1.0, 6))
            asked = (overrides or {}).get("env", {})
            if "thrust_span" not in asked and env.thrust_headroom < env.thrust_span:
                # the lower half spans the same: with the exploration noise an asymmetric span
                # lowers the mean thrust, the policy learns to push up against it, and its
                # deterministic fixed point sits centimetres high (measured on fwcal: 8.3 cm
                # high without noise, 2.9 cm with it; symmetric, the model itself ends 1.3 cm off)
                env = env.replace(thrust_span=env.thrust_headroom)
        sim = population_simulation(env, named, randomize, seed, hover_pwm)
        fly = sim.rollout
    load_before = _host_load()
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    outcome = train_lowlevel(env, cfg, seed=seed, progress=progress, sim=sim)
    load_after = _host_load()
    evaluation, res = final_evaluation(outcome, fly)
    population = None
    if named is not None:
        from cfrl.services import hover_population as hp

        evaluation["flown_on"] = named.name
        population = hp.population_evaluation(lambda o: np.clip(outcome.net(o), -1.0, 1.0), env, named.name,
                                               members, hp.POPULATION_SEED, True, cfg.final_eval_steps,
                                               cfg.goal_tol_m, hover_pwm=hover_pwm, member_hover=True)

    from cfrl.analysis.hover_plots import plot_learning_curve, plot_trajectories_3d

    with tempfile.TemporaryDirectory(prefix="cfrl-hover-") as tmp:
        t = Path(tmp)
        title = f"hover {approach} (fast, seed {seed})"
        rows = [c.row() for c in outcome.curve]
        plot_learning_curve(rows, t / "learning_curve.png", title)
        plot_trajectories_3d(res, env.target, t / "trajectories.png", title)
        files: dict[str, bytes | Path] = {
            WEIGHTS_FILE: outcome.net.to_bytes(), "learning_curve.csv": _curve_csv(rows),
            "learning_curve.png": t / "learning_curve.png", "trajectories.png": t / "trajectories.png"}

        manifest = {
            "approach": approach,
            "config": {"name": "fast", "env": env.to_dict(), "train": cfg.to_dict()},
            "trainer": TRAINERS[cfg.algo],
            "seed": seed, "timesteps": outcome.timesteps, "wall_time_s": round(outcome.wall_s, 3),
            "wall_time_by_part_s": {k: round(v, 3) for k, v in outcome.profile_s.items()},
            "host": {"cores": os.cpu_count(), "load_1min_before": load_before,
                     "load_1min_after": load_after},
            "training_converged": outcome.converged, "training_converged_at": outcome.converged_at,
            "weights_from_timestep": outcome.best_at,
            "evaluation": evaluation,
            "policy": lowlevel_manifest(env, outcome.net, outcome.hover_pwm,
                                        hover_from_takeoff=named is not None),
            "created_utc": started,
            "software": provenance.software(torch_threads=cfg.torch_threads),
            "reproduce": f"cfrl train hover --approach {approach} --config fast --seed {seed}"
                         + (f" --timesteps {timesteps}" if timesteps is not None else "")
                         + (f" --max-wall-s {max_wall_s:g}" if max_wall_s is not None else ""),
        }
        if gains is not None:
            # the set its take-off and landing fly (cfrl hover pushes it and checks it)
            manifest["gains"] = {"id": gains.ident, "sha256": gains.sha256, "version_id": gains.version_id}
            manifest["reproduce"] += f" --gains {gains.ident.removeprefix('gains/')}"
        if named is not None:
            from cfrl.services import hover_population as hp

            # the model trained on, and the policy across the population around it
            manifest["sim_model"] = hp.model_record(named, randomize, Spread())
            manifest["population_evaluation"] = population
            manifest["reproduce"] += f" --model {named.name}" + (" --randomize" if randomize else "") \
                + f" --members {members}"
        extra = provenance.beyond_flags(overrides)
        if extra:
            # the reproduce line alone would not remake it (cfrl policies reproduce refuses)
            manifest["reproduce_overrides"] = extra
        v = write_version("hover", files, manifest, root=root)
    return {"command": "train hover", "version": v.name, "path": str(v.path), "approach": approach,
            "config": "fast", "seed": seed, "timesteps": outcome.timesteps,
            "timestep_budget": cfg.timesteps, "wall_time_s": outcome.wall_s,
            "training_converged": outcome.converged, "training_converged_at": outcome.converged_at,
            "weights_from_timestep": outcome.best_at, "converged": evaluation["converged"],
            "disturbance": None,
            "evaluation": [evaluation["origin"], evaluation["report_unseen"], *evaluation["heldout"]],
            "files": sorted(v.manifest["files"]), "sim_model": v.manifest.get("sim_model"),
            "evaluation_flown_on": evaluation.get("flown_on"),
            "population_evaluation": v.manifest.get("population_evaluation")}


def home_rollout(pol: LowLevelPolicy) -> EvalRollout:
    """The flights a low-level policy's own evaluations fly: the model it was trained on with
    its effects (a version trained with ``--model``, its ``sim_model``), else the env's
    nominal CF2X."""
    sm = pol.manifest.get("sim_model")
    if not sm:
        return lowlevel_rollout
    return lowlevel_nominal_rollout(load_named(sm["name"]), pol.hover_pwm)


def rollout_any(pol: Any, starts: np.ndarray, steps: int | None = None, arrive_m: float = 0.05,
                wind_n: np.ndarray | None = None, actor: Any = None) -> list[EpisodeResult]:
    """Evaluation episodes of any hover policy (default: its own episode length); ``actor``
    replaces ``pol.act_batch`` (to count steps)."""
    n = steps or default_steps(pol)
    act = actor or pol.act_batch
    if isinstance(pol, LowLevelPolicy):
        return home_rollout(pol)(act, pol.env, starts, n, arrive_m, wind_n=wind_n)
    from cfrl.rl.hover.eval import rollout

    return rollout(act, pol.env, starts, n, arrive_m, wind_n=wind_n)


def rerun_lowlevel_evaluation(spec: str, root: Path | None = None) -> dict[str, Any]:
    """Fly a stored low-level version's recorded evaluation again with the shipped weights:
    what its manifest's ``evaluation`` (without ``training_evaluation``) would hold today."""
    pol = load_any_policy(spec, root)
    if not isinstance(pol, LowLevelPolicy):
        raise ConfigError(f"{spec} is not a low-level policy")
    rec = pol.manifest.get("evaluation") or {}
    steps, arrive = int(rec.get("steps") or default_steps(pol)), float(rec.get("arrive_m") or 0.05)
    res = home_rollout(pol)(pol.act_batch, pol.env, evaluation_starts(pol.env.start), steps, arrive)
    out = {"steps": steps, "arrive_m": arrive, **judge(res, pol.env.target),
           "episodes": [r.summary() for r in res[:2]]}
    if pol.manifest.get("sim_model"):
        out["flown_on"] = pol.manifest["sim_model"]["name"]
    return out


def heldout_evaluation(spec: str, root: Path | None = None, steps: int | None = None) -> dict[str, Any]:
    """Any hover version from its own start, [3, 3, 3] and the held-out starts."""
    pol = load_any_policy(spec, root)
    res = rollout_any(pol, evaluation_starts(pol.env.start), steps)
    return {"policy": pol.name, "approach": pol.approach, "weights_sha256": pol.weights_sha256,
            **judge(res, pol.env.target)}


__all__ = ["LowLevelEnvConfig", "heldout_evaluation", "judge", "rollout_any", "train_lowlevel_job"]
