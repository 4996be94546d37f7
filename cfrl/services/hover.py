"""Hover policy jobs: ``cfrl train hover`` and ``cfrl eval hover``.

Training writes the next ``policies/hover/vN/`` through the registry: the weights in
safetensors (``actor.safetensors``), the learning curve (CSV and PNG), the evaluation's 3D
trajectory plot, and a manifest with the configs, approach, seed, wall time and evaluation
(the registry adds a sha256 of every file).  An SB3 zip may be kept beside them for resuming
training; nothing that flies ever loads it.
"""

from __future__ import annotations

import csv
import io
import logging
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.errors import CfrlError, ConfigError
from cfrl.rl.common import provenance
from cfrl.rl.common.policy import WEIGHTS_FILE
from cfrl.rl.common.registry import policies_root, write_version
from cfrl.rl.common.side import Side
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.eval import EpisodeResult, rollout
from cfrl.rl.hover.policy import load_policy, policy_manifest
from cfrl.rl.hover.train import Progress, TrainOutcome, actor_of, fly_network, train
from cfrl.rl.hover.train_config import preset
from cfrl.rl.hover.wind import TrainingWind, force_steps
from cfrl.services.inputs import (
    MAX_EPISODES,
    MAX_SEED,
    MAX_STEPS,
    MAX_TIMESTEPS,
    MAX_WAIT_S,
    require_at_most,
)
from cfrl.services.outputs import check_folder, check_output, write_with
from cfrl.services.progress import announce_loop

_log = logging.getLogger(__name__)

UNSEEN_START = (3.0, 3.0, 3.0)
"""The report's generalisation start, never used for training or early stopping."""
CLIMB_BELOW_M = 0.05
"""The ``climb_below_m`` of a closed-loop (discrete, open-loop) policy trained with
``--model``, m: the env's ``min_setpoint_z_m``, above the 1 cm a drone rests at and its estimate
noise."""
ORIGIN_TOL_M = 0.05
UNSEEN_TOL_M = 0.10
"""The issue's convergence targets: final distance from the origin start and from [3, 3, 3]."""


def _curve_csv(outcome: TrainOutcome) -> bytes:
    buf = io.StringIO()
    rows = [p.row() for p in outcome.curve]
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["timesteps"])
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue().encode()


def _episode_dicts(res: Sequence[EpisodeResult]) -> list[dict[str, Any]]:
    return [r.summary() for r in res]


def evaluate_final(actor: Callable[[np.ndarray], np.ndarray], env: HoverEnvConfig, steps: int,
                   arrive_m: float, fly: Callable[..., list[EpisodeResult]] = rollout
                   ) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """The manifest's evaluation: the env's start and the unseen start [3, 3, 3], ``steps``
    actions each, flown together as one batch of two (as recorded at training time) by
    ``fly`` (the report's CF2X; a policy trained on a calibrated model flies that model)."""
    starts = np.array([env.start, UNSEEN_START], dtype=float)
    res = fly(actor, env, starts, steps, arrive_m)
    origin, unseen = res
    ok = (not origin.crashed and not unseen.crashed and origin.final_distance_m < ORIGIN_TOL_M
          and unseen.final_distance_m < UNSEEN_TOL_M)
    ev = {"steps": steps, "arrive_m": arrive_m,
          "targets": {"start_final_distance_m": ORIGIN_TOL_M, "unseen_final_distance_m": UNSEEN_TOL_M},
          "episodes": _episode_dicts(res), "converged": ok}
    return ev, res


def not_converged_line(summary: dict[str, Any]) -> str | None:
    """One line saying how a trained version missed the convergence bar, or None when it met
    it (``summary``: :func:`train_hover_job`'s)."""
    if summary["converged"]:
        return None
    bars = (ORIGIN_TOL_M, UNSEEN_TOL_M)
    parts = []
    for ep, bar, what in zip(summary["evaluation"], bars, ("its start", "the unseen start"), strict=False):
        d = ep["final_distance_m"]
        fate = "crashed" if ep.get("crashed") else f"ended {100 * d:.1f} cm from the target"
        parts.append(f"from {what} it {fate} (bar {100 * bar:.0f} cm)")
    return (f"{summary['version']} was written but did not converge: {'; '.join(parts)}; "
            "train longer (--timesteps) or with another --seed before flying it")


def final_evaluation(outcome: TrainOutcome, fly: Callable[..., list[EpisodeResult]] = rollout,
                     side: Side | None = None) -> tuple[dict[str, Any], list[EpisodeResult]]:
    """The origin-style start and the unseen start [3, 3, 3], full-length episodes, flown by
    ``fly`` (see :func:`evaluate_final`); with ``side`` running a second process (and ``fly``
    the report's CF2X) the held-out batch flies there meanwhile (the same batch)."""
    env, cfg = outcome.env, outcome.train
    actor = actor_of(outcome.net, env.approach)
    # beside the recorded pair: the origin, [3, 3, 3] and the held-out starts, one batch
    from cfrl.services.hover_lowlevel import evaluation_starts, judge

    held_starts = evaluation_starts(env.start)
    there = None
    if side is not None and side.parallel and fly is rollout:
        there = side.submit(fly_network, outcome.net, env.approach, env, held_starts,
                            cfg.final_eval_steps, cfg.goal_tol_m, 0)
    ev, res = evaluate_final(actor, env, cfg.final_eval_steps, cfg.goal_tol_m, fly)
    ev["training_evaluation"] = _episode_dicts(outcome.last_eval)
    held = there.result() if there is not None else fly(actor, env, held_starts, cfg.final_eval_steps,
                                                         cfg.goal_tol_m)
    ev["heldout"] = judge(held, env.target)
    return ev, res


def _curve_figure(rows: list[dict[str, float]], out: Path, title: str) -> Path:
    from cfrl.analysis.hover_plots import plot_learning_curve  # matplotlib: where it draws only

    return plot_learning_curve(rows, out, title)


def _paths_figure(res: list[EpisodeResult], target: Sequence[float], out: Path, title: str) -> Path:
    from cfrl.analysis.hover_plots import plot_trajectories_3d

    return plot_trajectories_3d(res, target, out, title)


def warm_side() -> None:
    """Import, in the worker beside a training, what its evaluations and figures need."""
    import cfrl.analysis.hover_plots  # noqa: F401
    import cfrl.services.hover_lowlevel  # noqa: F401


def rerun_recorded_evaluation(policy: str, root: Path | None = None) -> dict[str, Any]:
    """Fly a stored version's recorded evaluation again with the shipped weights (through
    :func:`load_policy`, as ``cfrl hover`` and ``cfrl eval hover`` load them); returns what its
    manifest's ``evaluation`` (without ``training_evaluation``) would hold today."""
    pol = load_policy(policy, root)
    recorded = pol.manifest.get("evaluation") or {}
    train_cfg = pol.manifest.get("config", {}).get("train", {})
    steps = int(recorded.get("steps") or train_cfg.get("final_eval_steps", 200))
    arrive = float(recorded.get("arrive_m") or train_cfg.get("goal_tol_m", 0.05))
    ev, _ = evaluate_final(pol.act_batch, pol.env, steps, arrive, _home_rollout(pol.manifest))
    if pol.manifest.get("sim_model"):
        ev["flown_on"] = pol.manifest["sim_model"]["name"]
    return ev


def _home_rollout(manifest: dict[str, Any]) -> Callable[..., list[EpisodeResult]]:
    """The flights a closed-loop version's own evaluation flies: the calibrated model it was
    trained on with its effects (``sim_model``), else the report's CF2X."""
    sm = manifest.get("sim_model")
    if not sm:
        return rollout
    from cfrl.rl.hover.population_batch import nominal_rollout
    from cfrl.sim.models import load_named

    return nominal_rollout(load_named(sm["name"]))


def training_gains(model: str | None, gains: str | None, root: Path | None = None) -> Any:
    """The gain set a policy trains on (a :class:`~cfrl.rl.common.registry.GainsRef`), or None
    for the firmware's (the report's CF2X without ``--gains``).  ``gains`` when given; for a
    calibrated ``model`` the newest version whose feed-forward was trimmed for it
    (``cfrl gains trim`` or ``cfrl tune --sim --model``); without one, the firmware's (logged:
    a drone that needs a trim then stalls at take-off, and the flight says so)."""
    from cfrl.rl.common import registry

    if gains is not None:
        return registry.resolve_gains_ref(gains, root)
    if model is None or model == "cf2x":
        return None
    for name in reversed(registry.list_versions("gains", root)):
        try:
            v = registry.resolve("gains", name, root)
        except CfrlError:  # a version that does not verify is no candidate
            continue
        if (v.manifest.get("feed_forward") or {}).get("model") == model:
            return registry.resolve_gains_ref(name, root)
    _log.warning("no gain set under policies/gains has %s's feed-forward: training on the firmware's "
                 "(cfrl gains trim --model %s makes one)", model, model)
    return None


def training_wind(kind: str, magnitude_n: float, axes: str | Sequence[str], switch_every: int,
                  order: str) -> TrainingWind:
    """The validated training disturbance from ``cfrl train hover --disturbance …`` options
    (``axes`` a comma list such as ``x,z,xyz``)."""
    names = tuple(axes.split(",")) if isinstance(axes, str) else tuple(axes)
    # past the longest episode it never switches: a step disturbance, not switching
    require_at_most("--switch-every", switch_every, MAX_STEPS, "control steps (an episode's most)")
    return TrainingWind(kind=kind, magnitude_n=magnitude_n, axes=names, switch_every=switch_every,
                        order=order)


def train_hover_job(approach: str = "closed-loop", config: str = "fast", timesteps: int | None = None,
                    seed: int = 0, root: Path | None = None, progress: Progress | None = None,
                    keep_zip: bool = False, overrides: dict[str, Any] | None = None,
                    disturbance: TrainingWind | None = None, model: str | None = None,
                    randomize: bool = False, members: int | None = None,
                    gains: str | None = None, max_wall_s: float | None = None) -> dict[str, Any]:
    """Train, evaluate and write the next hover version; return the ``--json`` summary.

    ``max_wall_s`` stops the training after that much wall time, s (default the preset's:
    none for the SB3 approaches, 280 s for the low-level ones); the manifest records it and
    its ``reproduce`` line repeats it.

    ``overrides`` changes fields of the preset's learner config, and of its env config under
    the key ``env`` (benchmarks and tests use it; the manifest records the result).
    ``disturbance`` trains (and evaluates) under that wind, recorded in the manifest.
    ``model`` trains on that named model with its effects (``randomize``: a fresh population
    member each episode) and records the policy's evaluation across ``members`` members
    around it (default 20; :mod:`cfrl.services.hover_population`).  ``gains`` is the Mellinger
    set the policy flies on (a closed-loop policy's deltas, a low-level one's take-off and
    landing), recorded in the manifest; default: for a calibrated model, the newest gain set
    whose feed-forward was trimmed for it (:func:`training_gains`), else the firmware's.
    """
    if seed < 0:
        raise ConfigError("--seed must be >= 0")
    require_at_most("--seed", seed, MAX_SEED, "(a 32-bit seed)")  # numpy would raise past it
    require_at_most("--timesteps", timesteps, MAX_TIMESTEPS, "timesteps")
    if max_wall_s is not None:
        if not (math.isfinite(max_wall_s) and 0 < max_wall_s <= MAX_WAIT_S):
            raise ConfigError(f"--max-wall-s must be a positive number of seconds, at most {MAX_WAIT_S:.3g}, "
                              f"got {max_wall_s!r}")
        overrides = {**(overrides or {}), "max_wall_s": float(max_wall_s)}
    from cfrl.services import hover_population as hp

    named = hp.check_training(approach, config, model, randomize, members)
    gref = training_gains(named.name if named is not None else None, gains, root)
    members = hp.DEFAULT_MEMBERS if members is None else members
    check_folder((root or policies_root()) / "hover", "policies folder")  # before training
    if approach == "rates" and config == "report":
        raise ConfigError("the report has no rates approach: train it with --config fast")
    if approach in ("pure-rl", "rates") and config == "fast":
        # motor-level and thrust-and-rates policies: TD3 in torch on the low-level env
        if disturbance is not None or keep_zip:
            raise ConfigError("--disturbance and --keep-zip apply to the SB3 approaches only")
        from cfrl.services.hover_lowlevel import train_lowlevel_job

        return train_lowlevel_job(approach, timesteps=timesteps, seed=seed, root=root,
                                  progress=progress, overrides=overrides, named=named,
                                  randomize=randomize, members=members, gains=gref,
                                  max_wall_s=max_wall_s)
    job_t0 = time.perf_counter()
    env, cfg = preset(config, approach, timesteps)
    if gref is not None:
        env = env.replace(gains=gref.version_id or gref.ident)
    asked = (overrides or {}).get("env", {})
    if named is not None and approach != "pure-rl" and "climb_below_m" not in asked:
        # a drone with a few % headroom lifts only if it climbs straight off the floor
        env = env.replace(climb_below_m=CLIMB_BELOW_M)
    if overrides:
        changes = dict(overrides)
        env = env.replace(**changes.pop("env", {}))
        cfg = cfg.replace(**changes)
    wind = None
    if disturbance is not None:
        wind = disturbance
        # a schedule as long as this env's longest episode; a random order follows the seed
        env = env.replace(disturbance=force_steps(wind.schedule(env, seed), env))
    started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    _log.info("training hover %s (%s, seed %d)", approach, config, seed)
    sim: dict[str, Any] = {}
    if named is not None:
        from cfrl.rl.hover.population_batch import PopulationVecEnv, nominal_rollout
        from cfrl.sim.population import redraw_members

        draw = redraw_members(named, randomize, seed)
        sim = {"venv": PopulationVecEnv(env, cfg.n_envs, draw, seed=seed),
               "eval_rollout": nominal_rollout(named)}
    # the second core, where there is one: half of each periodic evaluation, the held-out
    # flights of the final one and the figures (the same episodes and figures, sooner)
    with Side() as side, tempfile.TemporaryDirectory(prefix="cfrl-hover-") as tmp:
        t = Path(tmp)
        if side.parallel:
            side.submit(warm_side)
        outcome = train(env, cfg, seed=seed, progress=announce_loop(progress, _log, "training hover"),
                        side=side, **sim)
        evaluation, res = final_evaluation(outcome, sim["eval_rollout"] if named is not None else rollout,
                                           side)
        if named is not None:
            evaluation["flown_on"] = named.name
        title = f"hover {approach} ({config}, seed {seed})"
        figures = [side.submit(_curve_figure, [p.row() for p in outcome.curve], t / "learning_curve.png",
                               title),
                   side.submit(_paths_figure, res, env.target, t / "trajectories.png", title)]
        population = None
        if named is not None:
            population = hp.population_evaluation(actor_of(outcome.net, env.approach), env, named.name,
                                                   members, hp.POPULATION_SEED, True, cfg.final_eval_steps,
                                                   cfg.goal_tol_m)
        check = outcome.export_check
        if check > 1e-4:
            raise ConfigError(f"exported network disagrees with the trained one by {check:g}")
        for f in figures:
            f.result()
        files: dict[str, bytes | Path] = {
            WEIGHTS_FILE: outcome.net.to_bytes(),
            "learning_curve.csv": _curve_csv(outcome),
            "learning_curve.png": t / "learning_curve.png",
            "trajectories.png": t / "trajectories.png",
        }
        if keep_zip:
            outcome.model.save(t / "sb3_model.zip")
            files["sb3_model.zip"] = t / "sb3_model.zip"
        manifest = _manifest(outcome, evaluation, started, check, keep_zip, wind)
        if max_wall_s is not None:
            manifest["reproduce"] += f" --max-wall-s {max_wall_s:g}"
        if gref is not None:
            manifest["gains"]["version_id"] = gref.version_id
            manifest["reproduce"] += f" --gains {gref.ident.removeprefix('gains/')}"
        if named is not None:
            # the model trained on, and the policy across the population around it
            manifest["sim_model"] = hp.model_record(named, randomize, hp.Spread())
            manifest["population_evaluation"] = population
            manifest["reproduce"] += f" --model {named.name}" + (" --randomize" if randomize else "") \
                + f" --members {members}"
        extra = provenance.beyond_flags(overrides)
        if extra:
            # the reproduce line alone would not remake it (cfrl policies reproduce refuses)
            manifest["reproduce_overrides"] = extra
        v = write_version("hover", files, manifest, root=root)
    return {"command": "train hover", "version": v.name, "id": v.id, "path": str(v.path),
            "approach": approach,
            "config": config, "seed": seed, "timesteps": outcome.timesteps,
            "timestep_budget": cfg.timesteps, "wall_time_s": outcome.wall_s,
            "job_wall_time_s": time.perf_counter() - job_t0,
            "training_converged": outcome.converged, "training_converged_at": outcome.converged_at,
            "weights_from_timestep": outcome.best_at,
            "converged": evaluation["converged"],
            "disturbance": v.manifest.get("disturbance"),
            "evaluation": evaluation["episodes"], "files": sorted(v.manifest["files"]),
            "sim_model": v.manifest.get("sim_model"),
            "population_evaluation": v.manifest.get("population_evaluation")}


def _manifest(outcome: TrainOutcome, evaluation: dict[str, Any], started: str, check: float,
              keep_zip: bool, wind: TrainingWind | None = None) -> dict[str, Any]:

    return {
        "approach": outcome.env.approach,
        "config": {"name": outcome.train.name, "env": outcome.env.to_dict(),
                   "train": outcome.train.to_dict()},
        "seed": outcome.seed,
        "timesteps": outcome.timesteps,
        "wall_time_s": round(outcome.wall_s, 3),
        "training_converged": outcome.converged,
        "training_converged_at": outcome.converged_at,
        "weights_from_timestep": outcome.best_at,
        "weights_from_network": outcome.best_network,
        "evaluation": evaluation,
        "policy": policy_manifest(outcome.env, outcome.net, outcome.hover_pwm),
        "gains": {"id": outcome.gains_id, "sha256": outcome.gains_sha256},
        "export_check_max_abs_diff": check,
        "resume_zip": ("sb3_model.zip: the last model, for resuming training only, never loaded to fly"
                       if keep_zip else None),
        "created_utc": started,
        "software": provenance.software(torch_threads=outcome.train.torch_threads),
        "reproduce": f"cfrl train hover --approach {outcome.env.approach} --config {outcome.train.name} "
                     f"--timesteps {outcome.train.timesteps} --seed {outcome.seed}"
                     + (f" {wind.cli_flags()}" if wind else ""),
        # the training wind (its force steps are under config.env.disturbance): None = calm
        "disturbance": None if wind is None else {
            **wind.to_dict(), "seed": outcome.seed,
            "schedule": wind.schedule(outcome.env, outcome.seed).to_dict()},
    }


def _jittered(start: np.ndarray, episodes: int, jitter_m: float, rng: np.random.Generator) -> np.ndarray:
    out = [start]
    for _ in range(episodes - 1):
        out.append(start + rng.uniform(-jitter_m, jitter_m, size=3))
    return np.stack(out)


def check_start(start: Sequence[float], env: Any) -> None:
    """ConfigError unless ``start`` (x y z, m) is one an episode of ``env`` can begin at: not
    below the floor, and within the env's ``bound_m`` of its target (beyond it the episode
    ends as a crash before the first action)."""
    where = " ".join(f"{v:g}" for v in start)
    if start[2] < 0.0:
        raise ConfigError(f"--start {where}: z is below the floor (0 m)")
    bound = getattr(env, "bound_m", None)
    far = math.dist(start, env.target)  # exact for 1e300 too, where a dot product overflows
    if bound is not None and far > bound:
        raise ConfigError(f"--start {where} is {far:.3g} m from the target "
                          f"{' '.join(f'{v:g}' for v in env.target)}; an episode ends beyond {bound:g} m")


def eval_hover_job(policy: str = "latest", start: Sequence[float] | None = None, episodes: int = 1,
                   steps: int | None = None, plot: Path | None = None, root: Path | None = None,
                   jitter_m: float = 0.1, seed: int = 0,
                   progress: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Evaluate a stored policy from ``start`` (default: its training start and [3, 3, 3]).

    ``progress(done, total)`` is called after each action of the (batched) episodes.

    The first episode from each start starts exactly there; further episodes start within
    ±``jitter_m`` of it (seeded), so ``episodes`` > 1 measures the spread.
    """
    if episodes < 1:
        raise ConfigError("--episodes must be at least 1")
    if seed < 0:
        raise ConfigError("--seed must be >= 0")
    if steps is not None and steps < 1:
        raise ConfigError("--max-steps must be at least 1")
    require_at_most("--seed", seed, MAX_SEED, "(a 32-bit seed)")
    require_at_most("--episodes", episodes, MAX_EPISODES, "per start")
    require_at_most("--max-steps", steps, MAX_STEPS, "actions per episode")
    check_output(plot, "--plot")
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy
    from cfrl.rl.hover.policy import default_steps, load_any_policy
    from cfrl.services.hover_lowlevel import mean_distance, rollout_any

    pol = load_any_policy(policy, root)
    if start is not None:
        if len(start) != 3 or not all(np.isfinite(start)):
            raise ConfigError("--start needs three finite numbers x y z (m)")
        check_start(start, pol.env)
        bases = [np.asarray(start, dtype=float)]
    else:
        bases = [np.asarray(pol.env.start, dtype=float), np.asarray(UNSEEN_START)]
    rng = np.random.default_rng(seed)
    starts = np.concatenate([_jittered(b, episodes, jitter_m, rng) for b in bases])
    train_cfg = pol.manifest.get("config", {}).get("train", {})
    arrive = float(train_cfg.get("goal_tol_m", 0.05))
    t0 = time.perf_counter()
    n_steps = steps or default_steps(pol)
    actor = pol.act_batch
    if progress is not None:
        done = [0]

        def actor(obs: np.ndarray) -> np.ndarray:  # counts the batched steps as they are taken
            done[0] += 1
            progress(min(done[0], n_steps), n_steps)
            return pol.act_batch(obs)

    res = rollout_any(pol, starts, n_steps, arrive, actor=actor)
    groups = []
    for i, b in enumerate(bases):
        eps = res[i * episodes:(i + 1) * episodes]
        finals = np.array([e.final_distance_m for e in eps])
        reach = [e.time_to_reach_s for e in eps if e.time_to_reach_s is not None]
        groups.append({"start": b.tolist(), "episodes": len(eps),
                       "final_distance_m": float(finals.mean()),
                       "final_distance_max_m": float(finals.max()),
                       "time_to_reach_s": float(np.mean(reach)) if len(reach) == len(eps) else None,
                       "reached": len(reach), "crashed": sum(e.crashed for e in eps),
                       "reward_per_step": float(np.mean([e.reward_per_step for e in eps])),
                       "mean_distance_10s_m": float(np.mean([mean_distance(e, pol.target) for e in eps]))})
    summary: dict[str, Any] = {
        "command": "eval hover", "policy": pol.name, "path": str(pol.path), "approach": pol.approach,
        "weights_sha256": pol.weights_sha256, "version_id": pol.version_id,
        "target": pol.target.tolist(), "steps": n_steps,
        "arrive_m": arrive, "results": groups, "episodes": _episode_dicts(res),
        "wall_time_s": time.perf_counter() - t0,
        # a low-level version trained with --model flies that model (the CF2X otherwise)
        "flown_on": (pol.manifest.get("sim_model") or {}).get("name") if isinstance(pol, LowLevelPolicy)
        else None}
    if plot is not None:
        from cfrl.analysis.hover_plots import plot_trajectories_3d

        firsts = [res[i * episodes] for i in range(len(bases))]
        title = f"hover policy {pol.name} ({pol.approach})"
        write_with(Path(plot), lambda tmp: plot_trajectories_3d(firsts, pol.env.target, tmp, title), "--plot")
        summary["plot"] = str(plot)
    return summary
