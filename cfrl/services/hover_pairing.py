"""What a hover policy was trained and verified on, and the checks ``cfrl hover`` makes with it.

A policy's manifest names the airframe model it was trained on (``sim_model``; the report's
CF2X without one) and the Mellinger gain set it flies on (``gains``: id, sha256 of the
values and, for a registry version, its version id): the closed-loop policies' position
deltas are executed by that set, and a low-level policy's take-off and landing are.  On
another airframe or another set the policy meets a drone it has never seen (a closed-loop
policy waits for a drone that sags under its setpoint; a low-level policy's thrust is centred
on another drone's hover), so ``cfrl hover`` refuses a known mismatch with one line unless
``--force``; ``--check-model NAME`` first flies the same policy on that model in the fast
simulation and refuses the flight when it misses there (:func:`twin_preflight`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.errors import ConfigError, PreflightError

CF2X = "cf2x"


@dataclass(frozen=True)
class Pairing:
    """The airframe and gain set a policy was trained and verified on."""

    model: str
    gains_id: str | None
    gains_sha256: str | None
    gains_version_id: str | None

    @property
    def gains_spec(self) -> str | None:
        """What resolves to the set again: its version id, else its name (``firmware``…)."""
        return self.gains_version_id or self.gains_id

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def pairing(manifest: dict[str, Any]) -> Pairing:
    """The pairing a policy's manifest records."""
    g = manifest.get("gains") or {}
    return Pairing(model=(manifest.get("sim_model") or {}).get("name", CF2X), gains_id=g.get("id"),
                   gains_sha256=g.get("sha256"), gains_version_id=g.get("version_id"))


def flown_model(uri: str, declared: str | None) -> str | None:
    """The airframe of the drone at ``uri``: what the operator declared (``--model``), else a
    simulated drone's own (``sim://?model=``), else unknown (None: a real drone)."""
    if declared is not None:
        return declared
    if uri.startswith("sim://"):
        from cfrl.firmware.options import parse_uri

        return parse_uri(uri).model
    return None


def check_pairing(pol_name: str, pair: Pairing, model: str | None, gains_sha256: str | None,
                  force: bool) -> list[str]:
    """ConfigError (one line) when the drone's model or the gain set to fly differ from what
    the policy was trained on, unless ``force``; the warnings to print (the mismatches
    forced through, an airframe cfrl cannot know)."""
    problems = []
    if model is not None and model != pair.model:
        problems.append(f"policy {pol_name} was trained and verified on the {pair.model} airframe, "
                        f"the drone is {model}")
    if gains_sha256 is not None and pair.gains_sha256 is not None and gains_sha256 != pair.gains_sha256:
        problems.append(f"policy {pol_name} was trained on gain set {pair.gains_id}, not the one given "
                        "with --gains")
    if problems and not force:
        raise ConfigError("; ".join(problems) + " (fly a policy trained for it, or --force)")
    warnings = [p + " (--force)" for p in problems]
    if model is None:
        warnings.append(f"the drone's airframe is not known: policy {pol_name} was verified on {pair.model} "
                        "(--model NAME declares it; --check-model NAME flies it there first)")
    return warnings


def twin_preflight(pol: Any, model: str, goal: np.ndarray, duration_s: float, tolerance_m: float,
                   gains: str | None) -> dict[str, Any]:
    """Fly ``pol`` on ``model`` in the fast simulation (its effects; the closed-loop ones on
    ``gains``) from its own start to ``goal`` for ``duration_s`` of simulated time; PreflightError (exit 5)
    when it ends farther than ``tolerance_m`` from the goal or crashes, else what it measured."""
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy
    from cfrl.rl.hover.lowlevel_population import lowlevel_nominal_rollout as lowlevel_nominal
    from cfrl.rl.hover.population_batch import nominal_rollout
    from cfrl.sim.models import load_named

    named = load_named(model)
    env = dataclasses.replace(pol.env, target=tuple(float(v) for v in goal))
    steps = max(1, int(round(duration_s * pol.control_hz)))
    start = np.asarray([pol.env.start], dtype=float)
    if isinstance(pol, LowLevelPolicy):
        from cfrl.rl.hover.lowlevel_population import hover_command

        fly = lowlevel_nominal(named, hover_command(pol.approach, named.model, named.effects))
        (res,) = fly(pol.act_batch, env, start, steps, 0.05)
    else:
        if gains is not None:
            env = env.replace(gains=gains)
        # as long as the flight: a closed-loop action lasts until the drone arrives (or a
        # step timeout), so on a drone that never lifts 1 s each, not one control period
        (res,) = nominal_rollout(named)(pol.act_batch, env, start, steps, 0.05, max_time_s=duration_s)
    out = {"model": model, "start": start[0].tolist(), "steps": res.steps, "flown_s": float(res.t[-1]),
           "final_distance_m": float(res.final_distance_m), "crashed": bool(res.crashed)}
    if res.crashed or not res.final_distance_m <= tolerance_m:
        what = "crashed" if res.crashed else f"ended {100 * res.final_distance_m:.1f} cm from the target"
        raise PreflightError(f"twin preflight on {model}: policy {pol.name} {what} in the fast simulation "
                             f"(tolerance {100 * tolerance_m:g} cm); not flying it")
    return out
