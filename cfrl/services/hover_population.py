"""Hover policies trained and judged on a population around a calibrated model.

``cfrl train hover --model NAME [--randomize]`` trains a hover policy on the named model with
its identified effects (:func:`cfrl.sim.models.load_named`), with ``--randomize`` on a fresh
member of :func:`cfrl.sim.population.sample` every episode: the controller-based approaches
(closed-loop, open-loop, discrete, and pure-rl of the report's config: the SB3 approaches on
:class:`~cfrl.rl.hover.batch.HoverBatch`) and the low-level ones (pure-rl and rates of the
fast config, :mod:`cfrl.rl.hover.lowlevel_population`, through
:func:`cfrl.services.hover_lowlevel.train_lowlevel_job`).  ``cfrl eval hover --policy vN
--model NAME [--randomize]`` flies any stored policy across the population, the low-level
ones on their own env with its randomisation off, each member's airframe and effects under
their commands and the actions centred on their manifest's ``hover_pwm``.

The evaluation: every member flies the policy's training start and the unseen start
[3, 3, 3] (one batch, :func:`~cfrl.rl.hover.population_batch.population_rollout`); per
start the distribution of the final distance to the target and of the mean distance over
the first 10 s (median and worst 10 % = the 90th percentile, over the members that stay
stable) and the unstable fraction.  Member 0 is the model itself (``nominal``).  A training
run records this (randomised, ``members`` members, population seed 0) in its manifest, so
``cfrl eval hover --policy vN --model NAME --randomize --members M`` reproduces it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from cfrl.errors import ConfigError
from cfrl.rl.hover.config import HoverEnvConfig
from cfrl.rl.hover.eval import EpisodeResult
from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
from cfrl.rl.hover.lowlevel_eval import MEAN_DISTANCE_HORIZON_S, mean_distance
from cfrl.rl.hover.lowlevel_population import approach_headroom, lowlevel_population_rollout
from cfrl.rl.hover.population_batch import population_rollout
from cfrl.services.inputs import MAX_MEMBERS, require_at_most
from cfrl.sim.models import NamedModel, effects_sha256, load_named, model_sha256
from cfrl.sim.population import Spread, sample

UNSTABLE_M = 0.5
"""A member that ends farther than this from the hover point (or crashes, or turns
non-finite) is unstable: half the climb from the report's origin start to its 1 m target; a
member resting on the floor under the target ends 0.99 m away."""
UNSEEN_START = (3.0, 3.0, 3.0)
"""The report's generalisation start (as :data:`cfrl.services.hover.UNSEEN_START`)."""
DEFAULT_MEMBERS = 20
"""Members of the population a training run records and ``eval hover --model`` flies by
default (member 0 the model itself)."""
POPULATION_SEED = 0
"""The seed of the recorded population (training draws its members from the training seed)."""


def check_members(members: int) -> int:
    if isinstance(members, bool) or not isinstance(members, int) or members < 1:
        raise ConfigError(f"--members must be at least 1, got {members!r}")
    require_at_most("--members", members, MAX_MEMBERS, "drones")
    return members


def model_record(named: NamedModel, randomize: bool, spread: Spread) -> dict[str, Any]:
    """The model a policy was trained on, as its manifest records it."""
    return {"name": named.name, "sha256": model_sha256(named.model),
            "effects": named.effects.to_dict(), "effects_sha256": effects_sha256(named.effects),
            "randomize": randomize, "spread": spread.to_dict() if randomize else None}


def _stats(values: np.ndarray, stable: np.ndarray) -> dict[str, float | None]:
    ok = values[stable]
    if not len(ok):
        return {"median": None, "worst10": None}
    return {"median": float(np.median(ok)), "worst10": float(np.percentile(ok, 90))}


def judge_population(res: list[EpisodeResult], starts: np.ndarray, members: int,
                     target: np.ndarray) -> dict[str, Any]:
    """The distribution per start of episodes ``res`` (start-major, ``members`` per start)."""
    out = []
    for s, start in enumerate(starts):
        eps = res[s * members:(s + 1) * members]
        final = np.array([e.final_distance_m for e in eps])
        mean = np.array([mean_distance(e, target) for e in eps])
        crashed = np.array([e.crashed for e in eps])
        with np.errstate(invalid="ignore"):
            unstable = crashed | ~np.isfinite(final) | ~np.isfinite(mean) | (final > UNSTABLE_M)
        out.append({"start": [float(v) for v in start],
                    "final_distance_m": _stats(final, ~unstable),
                    "mean_distance_10s_m": _stats(mean, ~unstable),
                    "unstable_fraction": float(np.mean(unstable)),
                    "nominal": {"final_distance_m": float(final[0]), "mean_distance_10s_m": float(mean[0]),
                                "unstable": bool(unstable[0])},
                    "members_final_distance_m": [float(v) for v in final]})
    return {"results": out,
            "unstable_fraction": float(np.mean([r["unstable_fraction"] for r in out]))}


def population_evaluation(actor: Callable[[np.ndarray], np.ndarray], env: HoverEnvConfig | LowLevelEnvConfig,
                          model: str,
                          members: int = DEFAULT_MEMBERS, seed: int = POPULATION_SEED,
                          randomize: bool = True, steps: int = 200, arrive_m: float = 0.05,
                          spread: Spread = Spread(), hover_pwm: float | None = None,
                          member_hover: bool = False) -> dict[str, Any]:
    """``actor`` flown by ``members`` members around ``model`` from the env's start and
    [3, 3, 3], ``steps`` actions each (see the module notes).  A low-level policy's actions
    are centred on ``hover_pwm`` (its manifest's; default the model's plain hover PWM), and
    the record adds, per member, the headroom its approach leaves above hover
    (:func:`~cfrl.rl.hover.lowlevel_population.approach_headroom` at the end of the episode:
    negative where no policy of that approach can hold the member in the air) and the
    fraction of such members.  ``member_hover``: each member centred on its own hover command
    (a policy that measures its drone's after take-off)."""
    check_members(members)
    named = load_named(model)
    pop = sample(named.model, named.effects, members, seed, spread, randomize)
    starts = np.array([env.start, UNSEEN_START], dtype=float)
    extra: dict[str, Any] = {}
    if isinstance(env, LowLevelEnvConfig):
        res = lowlevel_population_rollout(actor, env, pop, starts, steps, arrive_m, hover_pwm,
                                          member_hover=member_hover)
        # judged at the end of the episode, the battery at its lowest
        room = approach_headroom(env.approach, pop.models, pop.effects, steps * env.period_s)
        extra = {"hover_pwm": hover_pwm, "members_hover_headroom": [float(v) for v in room],
                 "cannot_hover_fraction": float(np.mean(room < 0.0))}
    else:
        res = population_rollout(actor, env, pop, starts, steps, arrive_m)
    return {"model": model, "model_sha256": model_sha256(named.model),
            "effects_sha256": effects_sha256(named.effects), "members": members, "seed": seed,
            "randomized": randomize, "spread": spread.to_dict() if randomize else None,
            "steps": steps, "arrive_m": arrive_m, "unstable_above_m": UNSTABLE_M,
            "mean_distance_horizon_s": MEAN_DISTANCE_HORIZON_S,
            **judge_population(res, starts, members, np.asarray(env.target, dtype=float)), **extra}


def eval_hover_population_job(policy: str, model: str, randomize: bool = False,
                              members: int = DEFAULT_MEMBERS, seed: int = POPULATION_SEED,
                              steps: int | None = None, root: Any = None) -> dict[str, Any]:
    """``cfrl eval hover --model``: a stored policy across the population around ``model``
    (without ``randomize``: ``members`` copies of the model itself)."""
    import time

    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy
    from cfrl.rl.hover.policy import default_steps, load_any_policy

    check_members(members)
    if steps is not None and steps < 1:
        raise ConfigError("--max-steps must be at least 1")
    if seed < 0:
        raise ConfigError("--seed must be >= 0")
    load_named(model)  # an unknown model before the policy is loaded
    pol = load_any_policy(policy, root)
    train_cfg = pol.manifest.get("config", {}).get("train", {})
    arrive = float(train_cfg.get("goal_tol_m", 0.05))
    t0 = time.perf_counter()
    low = isinstance(pol, LowLevelPolicy)
    ev = population_evaluation(pol.act_batch, pol.env, model, members, seed, randomize,
                               steps or default_steps(pol), arrive, hover_pwm=pol.hover_pwm if low else None,
                               member_hover=low and pol.hover_from_takeoff)
    return {"command": "eval hover", "policy": pol.name, "path": str(pol.path), "approach": pol.approach,
            "weights_sha256": pol.weights_sha256, "version_id": pol.version_id,
            "target": pol.target.tolist(), "trained_on": pol.manifest.get("sim_model"),
            "population": ev, "wall_time_s": time.perf_counter() - t0}


def check_training(approach: str, config: str, model: str | None, randomize: bool,
                   members: int | None) -> NamedModel | None:
    """The named model ``cfrl train hover --model`` trains on (None without ``--model``), or
    ConfigError for a combination it does not support (``members`` None: the default)."""
    if model is None:
        if randomize or members is not None:
            flag = "--randomize" if randomize else "--members"
            raise ConfigError(f"{flag} needs --model NAME (the model the population is drawn around; "
                              "cf2x for the report's airframe)")
        return None
    if members is not None:
        check_members(members)
    return load_named(model)
