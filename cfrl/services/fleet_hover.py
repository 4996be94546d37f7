"""``cfrl fleet hover --policy VERSION``: every enabled drone flies a stored hover policy (as
``cfrl hover`` flies one, :mod:`cfrl.services.hover_flight`) toward its target moved by where it
stands, all started together, each judged on its own clock (final distance, verdict with
``--tolerance``), one MCAP.

The fleet flight is :mod:`cfrl.services.fleet_engine`'s (pre-flight separation check, start
line, shared abort, separation guard, one log).  A hover policy lifts the drone itself from
where it stands, so its start line is on the floor: each drone, once linked and through its
preflight, waits standing until every drone is ready, then all start their policies at one
host instant.  For the pre-flight check a drone's plan is the target held for ``duration`` s,
reached straight up from where it stands then straight across (the policy's own route there
is its own; the guard watches it in flight).  Position-delta policies only (the kinds
``cfrl hover`` flies through the Mellinger); a low-level one is refused with one line.  SI
units: m, s.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.trajectories import Hover
from cfrl.errors import ConfigError
from cfrl.flight.fleet_sync import START_WAIT_S, StartLine
from cfrl.flight.policy_loop import check_flyable, run_policy
from cfrl.services.fleet_engine import DronePlan, FleetSpec, check_options, fly_fleet
from cfrl.services.fleet_flight import _prepare
from cfrl.services.flight_run import FlightContext, LogSpec, flight_limits, gain_set
from cfrl.services.hover_flight import MAX_DURATION_S, MIN_DURATION_S, TOLERANCE_M, _hover_summary
from cfrl.services.hover_pairing import check_pairing, flown_model, pairing
from cfrl.services.inputs import require_finite
from cfrl.services.verdict import check_threshold, hover_verdict

HOVER_KEYS = ("final_distance_m", "truth_final_distance_m", "time_to_reach_s", "actions", "ticks",
              "late_ticks", "duration_s")


def fleet_hover(fleet_file: str | Path, *, policy: str, target: tuple[float, float, float] | None = None,
                duration: float = 15.0, deck: str = "lighthouse", gains: str | None = None,
                log: LogSpec = None, min_separation: float | None = None, on_abort: str = "land",
                tolerance: float = TOLERANCE_M, hold_s: float = 2.0, force: bool = False,
                limits: FlightLimits | None = None,
                progress: Callable[[str, float | None], None] | None = None,
                live: int | None = None) -> dict[str, Any]:
    """Every enabled drone flies ``policy`` toward ``target`` (default: the policy's own) moved
    by its ``initial_position`` (Lighthouse: world frame; Flow: unshifted, about its take-off
    point) for ``duration`` s, then lands; each drone's row as ``cfrl hover``'s summary (final
    distance, time to reach, RMSE over the last ``hold_s`` s, on its own clock) with its
    verdict (``tolerance`` m).  Refusals as :func:`~cfrl.services.fleet_flight.fleet_fly_helix`'s,
    plus the policy's (unverified, low-level, trained on another airframe or gain set unless
    ``force``) and a target under 0.2 m.  ``live``: a port for the Foxglove live view of every
    drone (each drone's target drawn beside it)."""
    require_finite(target=target, duration=duration, tolerance=tolerance)
    check_threshold(tolerance, "--tolerance")
    if not MIN_DURATION_S <= duration <= MAX_DURATION_S:
        raise ConfigError(f"--duration must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s, "
                          f"got {duration:g}")
    lim = flight_limits(limits)
    sep = check_options(deck, on_abort, min_separation, "position", lim)
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy
    from cfrl.rl.hover.policy import load_any_policy

    pol = load_any_policy(policy)  # verified (sha256 of every file) before anything else
    if isinstance(pol, LowLevelPolicy):
        raise ConfigError(f"fleet hover flies position-delta policies; hover/{pol.name} is a low-level "
                          f"{pol.approach} policy: fly it on one drone with cfrl hover")
    check_flyable(pol.approach)
    goal = np.asarray(target if target is not None else pol.target, dtype=float)
    if goal[2] < 0.2:
        raise ConfigError("the hover target must be at least 0.2 m above the floor")
    pair = pairing(pol.manifest)
    given_sha = gain_set(gains)[2] if gains is not None else None

    def fly(ctx: FlightContext, plan: DronePlan, line_up: StartLine, name: str) -> Any:
        line_up.wait_on_floor(name, ctx.session, START_WAIT_S)
        point = np.asarray(plan.traj.point, dtype=float)  # type: ignore[union-attr]
        if ctx.recorder is not None:
            ctx.recorder.target(point)  # drawn in Foxglove beside the drone
        return run_policy(ctx.session, pol, point, duration)

    def judge(ctx: FlightContext, flown: Any, plan: DronePlan) -> dict[str, Any]:
        return _hover_summary(ctx, flown, np.asarray(plan.traj.point, dtype=float),  # type: ignore[union-attr]
                              duration, hold_s)

    spec = FleetSpec("fleet hover", "hover", f"hover/{pol.name}", judge,
                     lambda p: {"target": [float(v) for v in p.traj.point]},  # type: ignore[union-attr]
                     HOVER_KEYS, fly=fly,
                     verdict=lambda r: hover_verdict(r["final_distance_m"], tolerance))
    run = _prepare(fleet_file, Hover(point=tuple(float(v) for v in goal), duration=duration), "hover",
                   f"--target {' '.join(f'{v:g}' for v in goal)}", ["fleet", "hover"],
                   {"policy": policy, "target": list(goal) if target else None, "duration": duration},
                   spec, deck=deck, gains=gains, log=log, sep=sep, on_abort=on_abort,
                   setpoints="position", rate_hz=pol.control_hz, lim=lim, max_rmse=None)
    warnings = sorted({w for p in run.plans
                       for w in check_pairing(pol.name, pair, flown_model(p.uri, None), given_sha, force)})
    # the set the policy was trained on, unless the operator chose another
    run.gains = gains if gains is not None else pol.env.gains
    run.flight_kw = {"policy": (f"hover/{pol.name}", pol.weights_sha256, pol.version_id),
                     "extra_attachments": {"policy_manifest.json": json.dumps(
                         pol.manifest, indent=2, sort_keys=True).encode()}}
    run.live = live
    out = fly_fleet(run, progress)
    out.update(policy=f"hover/{pol.name}", policy_version_id=pol.version_id, approach=pol.approach,
               tolerance_m=tolerance, warnings=warnings)
    return out


__all__ = ["fleet_hover"]
