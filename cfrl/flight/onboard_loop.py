"""``cfrl hover --policy VERSION --onboard``: a low-level policy flown by the drone itself.

The drone runs the policy as its out-of-tree controller (an app written by ``cfrl policies
export VERSION --onboard DIR``, flashed, or run by the twin with ``sim://?app=DIR``); the host
only starts and stops it:

1. take off with the high-level commander to :data:`~cfrl.flight.lowlevel_loop.MEASURE_HEIGHT_M`
   (a policy centred on the drone's own hover command measures it there, as a streamed flight
   does, and writes it to ``cfrlpol.hover``); the commander's hover setpoint stays in force
   on board, which keeps the supervisor's setpoint watchdog fed without the host;
2. write the target (``cfrlpol.tx/ty/tz``), select the out-of-tree controller
   (``stabilizer.controller`` = 6, checked on its echo: a firmware without one reads back the
   controller it keeps) and arm the app (``cfrlpol.enable`` = 1);
3. for ``duration_s`` of the drone's clock, only watch: read the state estimate at the
   policy's rate (for the summary) under the session's safety rules; no setpoint is sent;
4. point the high-level commander at where the drone is (one go-to), select the controller the
   take-off flew, disarm the app (pure-rl: release ``motorPowerSet`` first, which the app
   drives), and hand the landing to the session.

Lost link: the app itself stops the policy once the firmware's link reports down
(``crtpIsConnected``), asks the high-level commander to land and flies the firmware's PID on
its setpoints to the floor, where the supervisor stops the motors as after any landing
(:mod:`cfrl.onboard.app`).
"""

from __future__ import annotations

import copy
import time
from typing import Any

import numpy as np

from cfrl.errors import FlightError
from cfrl.flight import paramio
from cfrl.flight.lowlevel_loop import MEASURE_HEIGHT_M, LowLevelFlight, measure_hover_command
from cfrl.flight.policy_loop import PolicyTicks, start_event
from cfrl.flight.session import FlightSession

OOT_CONTROLLER = 6
"""``stabilizer.controller`` of the out-of-tree controller (``ControllerTypeOot``)."""
APP_GROUP = "cfrlpol"
TAKEOFF_S = 1.5
HANDBACK_S = 0.3
"""The go-to that moves the high-level commander's setpoint to the drone before it flies again, s."""


def _write(session: FlightSession, name: str, value: float | int) -> None:
    got = paramio.write(session.drone, name, value)
    if abs(float(got) - float(value)) > 1e-3 * max(1.0, abs(float(value))):
        raise FlightError(f"{name} reads {got} after writing {value}")


def check_app(session: FlightSession) -> None:
    """FlightError unless the drone runs a cfrl onboard app (its parameter group)."""
    if not paramio.has_param(session.drone, f"{APP_GROUP}.enable"):
        raise FlightError("the drone has no cfrl onboard app (no parameter cfrlpol.enable): flash one "
                          "written by cfrl policies export VERSION --onboard DIR, or fly sim://?app=DIR")


def run_onboard_policy(session: FlightSession, policy: Any, target: np.ndarray, duration_s: float
                       ) -> LowLevelFlight:
    """Fly ``policy`` onboard toward ``target`` (m) for ``duration_s`` (see the module)."""
    check_app(session)
    measured = None
    if policy.hover_from_takeoff:
        measured = measure_hover_command(session, policy.approach)
        policy = copy.copy(policy)
        policy.hover_pwm = measured
    else:
        session.takeoff(MEASURE_HEIGHT_M, TAKEOFF_S)
    clock = PolicyTicks(session, policy, target, duration_s, say_every=20)
    target = clock.target
    if measured is not None:
        _write(session, f"{APP_GROUP}.hover", float(np.float32(measured)))
    for axis, v in zip("xyz", target, strict=True):
        _write(session, f"{APP_GROUP}.t{axis}", float(np.float32(v)))
    before = int(paramio.read(session.drone, "stabilizer.controller"))
    got = int(paramio.write(session.drone, "stabilizer.controller", OOT_CONTROLLER))
    if got != OOT_CONTROLLER:
        raise FlightError(f"stabilizer.controller reads {got} after writing {OOT_CONTROLLER}: the drone's "
                          "firmware has no out-of-tree controller (built without CONFIG_CONTROLLER_OOT)")
    start_event(session, policy, target)
    window: list[int] = []
    try:
        _write(session, f"{APP_GROUP}.enable", 1)
        s = session.streams.latest()
        window.append(s.onboard_ms if s is not None else 0)
        session.event("onboard_start", f"policy {policy.name} flies itself (stabilizer.controller = "
                                       f"{OOT_CONTROLLER}, {APP_GROUP}.enable = 1)")
        for i, _, x in clock:
            clock.sent(i, x, time.time())
        s = session.streams.latest()
        window.append(s.onboard_ms if s is not None else window[0])
    finally:
        _hand_back(session, policy.approach, before)
    session.event("trajectory_end", f"{len(clock.host_t)} states watched, no setpoint sent")
    return LowLevelFlight(t0_host=clock.t0_host, t=np.asarray(clock.host_t), states=np.asarray(clock.states),
                          commands=np.empty((0, 4)), actions=0, ticks=clock.ticks, late_ticks=clock.late,
                          onboard_ms=np.asarray(clock.onboard_ms, dtype=float), hover_command=measured,
                          onboard_window_ms=(window[0], window[1]))


def _hand_back(session: FlightSession, approach: str, controller: int) -> None:
    """The drone back to the controller the take-off flew, on a setpoint where it is."""
    if session.drone.lost.is_set():
        return  # the app lands it (see the module); nothing reaches the drone any more
    s = session.streams.latest()
    if s is not None:
        session.go_to(np.asarray(s.pos, dtype=float), HANDBACK_S)
    # the controller first: a disarmed app idles the motors while it is still selected
    _write(session, "stabilizer.controller", controller)
    if approach == "pure-rl":
        _write(session, "motorPowerSet.enable", 0)
    _write(session, f"{APP_GROUP}.enable", 0)
    session.event("onboard_end", f"stabilizer.controller = {controller}, {APP_GROUP}.enable = 0")
