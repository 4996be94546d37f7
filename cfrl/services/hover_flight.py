"""``cfrl hover``: a learned hover policy of any approach flown on a drone (training and
evaluation in simulation are :mod:`cfrl.services.hover`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.gains import MellingerGains
from cfrl.control.trajectories import Hover
from cfrl.errors import ConfigError
from cfrl.flight.lowlevel_loop import LowLevelFlight, check_lowlevel_uri, run_lowlevel_policy
from cfrl.flight.policy_loop import PolicyFlight, check_flyable, run_policy
from cfrl.flight.session import Progress
from cfrl.flight.units import ONBOARD_CLOCK_WRAP_MS
from cfrl.services.flight_run import (
    FlightContext,
    FlightResult,
    LogSpec,
    check_inside,
    command_line,
    flight_limits,
    gain_set,
    run_flight,
    target_uri,
)
from cfrl.services.hover_pairing import check_pairing, flown_model, pairing, twin_preflight
from cfrl.services.inputs import require_finite
from cfrl.services.verdict import check_threshold, hover_verdict
from cfrl.sim.models import load_named

ARRIVE_M = 0.05
"""A hover counts as arrived within this distance of the target, m (as ``cfrl eval hover``)."""
TOLERANCE_M = 0.05
"""Default ``--tolerance``: a hover that ends farther from its target than this failed, m."""
MIN_DURATION_S = 1.0
MAX_DURATION_S = 600.0
"""``--duration`` bounds, s: at least one second of policy, at most a battery's worth."""


def hover(*, policy: str, target: tuple[float, float, float] | None = None, duration: float = 15.0,
          deck: str = "any", gains: str | MellingerGains | None = None, log: LogSpec = None,
          uri: str | None = None, limits: FlightLimits | None = None, hold_s: float = 2.0,
          progress: Progress | None = None, live: int | None = None,
          log_configs: list[Path] | None = None, tolerance: float = TOLERANCE_M, force: bool = False,
          model: str | None = None, check_model: str | None = None, onboard: bool = False) -> FlightResult:
    """Fly a learned hover policy on the host at its control rate from wherever the drone is,
    toward ``target`` (default: the policy's own), then land.

    Position-delta policies (50 Hz) stream position setpoints to the Mellinger, which runs
    the gain set the policy was trained with unless ``gains`` says otherwise.  Low-level
    policies (100 Hz) fly ``rates`` through any URI (cflib's manual rate setpoint, the
    firmware's PID rate loop) and ``pure-rl`` through ``sim://`` only (the firmware's
    motor-power path), refused with one line on any other URI before anything connects;
    ``gains`` does not apply to them.  Reports the final distance, the time to come within
    5 cm, and the per-axis RMSE and max error against the target over the last ``hold_s``
    seconds.  The summary's ``verdict`` fails when the drone ends more than ``tolerance`` m
    from the target.

    The policy flies on the airframe and gain set it was trained on
    (:mod:`cfrl.services.hover_pairing`): a drone of another model (``model`` as declared, or
    the ``sim://`` drone's own) or other ``gains`` is refused unless ``force``; with
    ``check_model`` the policy first flies that model in the fast simulation and the flight is
    refused (exit 5) when it misses there.

    ``onboard``: the drone flies a low-level policy itself, as its out-of-tree controller
    (:mod:`cfrl.flight.onboard_loop`; the URI as :mod:`cfrl.services.hover_onboard` makes it):
    the host takes off, arms the app, streams nothing for ``duration`` s, then lands it; the
    summary's ``setpoints_streamed_onboard`` counts the setpoints the drone took meanwhile
    (``sim://``)."""
    require_finite(target=target, duration=duration, tolerance=tolerance)
    check_threshold(tolerance, "--tolerance")
    if not MIN_DURATION_S <= duration <= MAX_DURATION_S:
        raise ConfigError(f"--duration must be in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}] s, "
                          f"got {duration:g}")
    from cfrl.rl.hover.lowlevel_policy import LowLevelPolicy
    from cfrl.rl.hover.policy import load_any_policy

    pol = load_any_policy(policy)  # verified (sha256 of every file) before anything else
    lowlevel = isinstance(pol, LowLevelPolicy)
    if not lowlevel:
        check_flyable(pol.approach)
    flown_uri = target_uri(uri, deck)
    app_tmp = None
    if onboard:
        from cfrl.services.hover_onboard import check_onboard, onboard_uri

        check_onboard(pol)
    elif lowlevel:
        check_lowlevel_uri(pol.approach, flown_uri)
    pair = pairing(pol.manifest)
    for name in (model, check_model):
        if name is not None:
            load_named(name)  # an unknown model fails here, before anything flies
    given_sha = gain_set(gains)[2] if gains is not None else None
    warnings = check_pairing(pol.name, pair, flown_model(flown_uri, model), given_sha, force)
    goal = np.asarray(target if target is not None else pol.target, dtype=float)
    lim = flight_limits(limits)
    check_inside(goal[None], lim, "target")
    if goal[2] < 0.2:
        raise ConfigError("the hover target must be at least 0.2 m above the floor")
    # the set the policy was trained on, unless the operator chose another; a low-level
    # policy's take-off and landing fly it (older low-level versions record none: the drone's)
    gain_spec = gains if gains is not None else (pair.gains_spec if lowlevel else pol.env.gains)
    twin = None
    if check_model is not None:
        twin = twin_preflight(pol, check_model, goal, duration, tolerance,
                              None if lowlevel else (gains if gains is not None else pol.env.gains))
    if onboard:
        flown_uri, app_tmp = onboard_uri(pol, flown_uri)  # last: it may build a temporary app
    line = command_line(["hover"], {"policy": policy, "onboard": onboard,
                                     "target": list(goal) if target else None,
                                     "duration": duration, "deck": deck, "uri": uri, "log": bool(log),
                                     "gains": gains if isinstance(gains, str) and not lowlevel else None})
    holder: dict[str, PolicyFlight | LowLevelFlight] = {}

    def body(ctx: FlightContext) -> dict[str, Any]:
        if ctx.recorder is not None:
            ctx.recorder.target(goal)  # drawn in Foxglove beside the drone
        if onboard:
            from cfrl.flight.onboard_loop import run_onboard_policy as fly
        else:
            fly = run_lowlevel_policy if lowlevel else run_policy
        flown = fly(ctx.session, pol, goal, duration)
        holder["flight"] = flown
        out = _hover_summary(ctx, flown, goal, duration, hold_s)
        if onboard:
            from cfrl.services.hover_onboard import window_setpoints

            out["hover_command_pwm"] = {"measured": flown.hover_command, "trained": pol.hover_pwm}
            out["controller"] = "out-of-tree app (stabilizer.controller = 6)"
            out["onboard_window_ms"] = list(flown.onboard_window_ms or ())
            out["setpoints_streamed_onboard"] = window_setpoints(ctx.drone, flown.onboard_window_ms)
        elif lowlevel:
            out["hover_command_pwm"] = {"measured": flown.hover_command, "trained": pol.hover_pwm}
            out["controller"] = ("PID rate loop (stabilizer.controller = 1)" if pol.approach == "rates"
                                 else "motor-power override (motorPowerSet)")
        return out

    try:
        summary = _run(line, flown_uri if onboard else uri, deck, gain_spec, log, lim, progress, pol, body,
                       live, log_configs)
    finally:
        if app_tmp is not None:
            import shutil

            shutil.rmtree(app_tmp, ignore_errors=True)
    summary["verdict"] = hover_verdict(summary["final_distance_m"], tolerance)
    summary["onboard"] = onboard
    summary["trained_on"] = pair.to_dict()
    summary["twin_preflight"] = twin
    summary["warnings"] = warnings
    summary["policy"] = f"hover/{pol.name}"
    summary["policy_version_id"] = pol.version_id
    summary["approach"] = pol.approach
    return FlightResult(summary=summary, flight=holder.get("flight"))  # type: ignore[arg-type]


def _run(line: str, uri: str | None, deck: str, gain_spec: Any, log: LogSpec, lim: FlightLimits,
         progress: Progress | None, pol: Any, body: Any, live: int | None,
         log_configs: list[Path] | None) -> dict[str, Any]:
    return run_flight(command="hover", command_line=line, uri=uri, deck=deck, gains=gain_spec,
                      log=log, limits=lim, progress=progress, setpoints="position",
                      rate_hz=pol.control_hz, body=body, trajectory="hover",
                      policy=(f"hover/{pol.name}", pol.weights_sha256, pol.version_id),
                      extra_attachments={"policy_manifest.json": json.dumps(
                          pol.manifest, indent=2, sort_keys=True).encode()}, live=live,
                      log_configs=log_configs)


def _hover_summary(ctx: FlightContext, pf: PolicyFlight | LowLevelFlight, goal: np.ndarray, duration: float,
                   hold_s: float) -> dict[str, Any]:
    from cfrl.analysis.metrics import tracking

    ref = Hover(point=tuple(goal), duration=duration)
    pos = pf.states[:, :3]
    # time since the first tick on the drone's clock (the onboard stamps of the states the
    # ticks acted on): a drone whose clock fell behind the host's is judged on its own
    own = len(pf.onboard_ms) == len(pos) and len(pos) > 0
    ms0 = float(pf.onboard_ms[0]) if own else 0.0
    t = (pf.onboard_ms - ms0) % ONBOARD_CLOCK_WRAP_MS / 1000.0 if own else pf.t - pf.t0_host
    dist = np.linalg.norm(pos - goal, axis=1)
    reach = np.flatnonzero(dist <= ARRIVE_M)
    k = t >= duration - hold_s
    m = tracking(pos[k], np.asarray(ref.sample(t[k])[0]))
    last = t >= duration - 0.5
    out: dict[str, Any] = {
        "target": [float(v) for v in goal], **m.to_dict(),
        "final_distance_m": float(np.linalg.norm(pos[last].mean(axis=0) - goal)),
        "time_to_reach_s": float(t[reach[0]]) if reach.size else None,
        "actions": pf.actions, "ticks": pf.ticks, "late_ticks": pf.late_ticks, "duration_s": duration}
    if isinstance(pf, LowLevelFlight) and pf.motor_writes_skipped is not None:
        out["motor_writes_skipped"] = pf.motor_writes_skipped
    if ctx.streams.has_truth:
        th, tob, tv = ctx.streams.snapshot("truth")
        from cfrl.flight.units import host_times

        tt = (tob - ms0) % ONBOARD_CLOCK_WRAP_MS / 1000.0 if own else host_times(th, tob) - pf.t0_host
        kk = (tt >= duration - 0.5) & (tt <= duration)
        if kk.any():
            out["truth_final_distance_m"] = float(np.linalg.norm(tv[kk, :3].mean(axis=0) - goal))
    return out


