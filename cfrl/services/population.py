"""Gain sets judged across a population of drones around a calibrated model.

``cfrl gains check vN --model NAME`` and the population evaluation that ``cfrl tune --sim
--model NAME --randomize`` records in its manifest: the report's helix flown by every member
of :func:`cfrl.sim.population.sample` (one numpy batch, the Mellinger on the kernel, the
model's identified effects between controller and rotors) with the gain set and with the
firmware defaults.  Reported: the distribution of each set's 3D helix RMSE (median, worst
10 % = the 90th percentile, unstable fraction) and the fraction of members on which the set
beats the defaults.  A set is "better than the defaults" only where it is across the
population.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.errors import ConfigError
from cfrl.services.inputs import MAX_MEMBERS, require_at_most
from cfrl.sim.models import effects_sha256, load_named, model_sha256
from cfrl.sim.population import Spread, sample
from cfrl.sim.population_helix import UNSTABLE_M, HelixTest, fly_helix

BEATS_TARGET = 0.9
"""The done-when bar of issue 19: a tuned set beats the defaults on ≥ 90 % of the members."""


def _stats(rmse: np.ndarray, unstable: np.ndarray) -> dict[str, Any]:
    ok = rmse[~unstable]
    return {"median_rmse_3d_m": float(np.median(ok)) if len(ok) else float("nan"),
            "worst10_rmse_3d_m": float(np.percentile(ok, 90)) if len(ok) else float("nan"),
            "unstable_fraction": float(np.mean(unstable))}


def evaluate(gains: MellingerGains, gains_id: str, model: str, n: int = 100, seed: int = 0,
             randomize: bool = True, spread: Spread = Spread(),
             defaults: MellingerGains = FIRMWARE_DEFAULTS, real_errors: bool = False,
             flights: Sequence[str | Path] | None = None) -> dict[str, Any]:
    """``gains`` and the firmware ``defaults`` on the helix across ``n`` members around
    ``model`` (see the module notes); the summary a manifest records.  ``real_errors``: each
    member flies a real flight's logged estimate error instead of its drawn one
    (:mod:`cfrl.services.population_real`), from the NanoBench CSVs ``flights`` when given
    (else the shared flights); the flights are recorded by file name and sha256."""
    if n < 1:
        raise ConfigError("a population evaluation needs at least one member")
    if flights and not real_errors:
        raise ConfigError("--flight names the flights of --real-errors: pass --real-errors too")
    named = load_named(model)
    pop = sample(named.model, named.effects, n, seed, spread, randomize)
    errors, origin, used = None, None, None
    if real_errors:
        from cfrl.services.population_real import real_estimate_errors

        errors, origin, used = real_estimate_errors(n, seed, flights=flights)
    # one batch, both sets on the same drones (the same estimate error too)
    rmse, unstable = fly_helix(pop.twice(), [gains] * n + [defaults] * n, errors=errors)
    r_set, r_def = rmse[:n], rmse[n:]
    u_set, u_def = unstable[:n], unstable[n:]
    beats = (~u_set) & (u_def | (r_set < r_def))
    return {"model": model, "model_sha256": model_sha256(named.model),
            "effects": named.effects.to_dict(), "effects_sha256": effects_sha256(named.effects),
            "members": n, "seed": seed, "randomized": randomize, "redrawn": pop.redrawn,
            "spread": spread.to_dict() if randomize else None,
            "test": {"helix": HelixTest().__dict__, "unstable_above_m": UNSTABLE_M},
            "gains": gains_id, "gains_sha256": gains.sha256(),
            "set": _stats(r_set, u_set), "defaults": _stats(r_def, u_def),
            "beats_defaults_fraction": float(np.mean(beats)),
            "better_than_defaults": bool(np.mean(beats) >= BEATS_TARGET),
            "nominal": {"set_rmse_3d_m": float(r_set[0]), "defaults_rmse_3d_m": float(r_def[0])},
            **({} if origin is None else {"estimate_errors": "real flights", "error_flights": used,
                                          "errors_from": origin})}


def check_gains(spec: str, model: str, n: int = 100, seed: int = 0,
                randomize: bool = True, real_errors: bool = False,
                flights: Sequence[str | Path] | None = None) -> dict[str, Any]:
    """``cfrl gains check``: the gain set ``spec`` (a version, ``latest``, a named set or a
    file) across the population around ``model`` (``real_errors``, ``flights``: see
    :func:`evaluate`)."""
    from cfrl.rl.common.registry import resolve_gains

    if isinstance(seed, bool) or not 0 <= seed < 2**32:
        raise ConfigError(f"--seed {seed}: the population seed is 0 to {2**32 - 1}")
    if isinstance(n, bool) or n < 1:  # named as the option the user gave (evaluate's is generic)
        raise ConfigError(f"--members must be at least 1, got {n!r}")
    require_at_most("--members", n, MAX_MEMBERS, "drones")
    gid, g, _ = resolve_gains(spec)
    return {"command": "gains check", **evaluate(g, gid, model, n, seed, randomize,
                                                 real_errors=real_errors, flights=flights)}
