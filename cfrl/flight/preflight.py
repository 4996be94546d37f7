"""Preflight checks: refuse to fly unless the drone is fit for the test asked of it.

In order: the power-on self test passed, supervisor not tumbled/locked/crashed, battery above
the limit, the named deck
present, the Mellinger controller selected, the Kalman estimator selected, reset
(``kalman.resetEstimation`` 1 then 0) and converged (max − min of the last 10 samples of
each ``kalman.varP*`` under 0.001, as Bitcraze's examples test it).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from cfrl.config import FlightLimits
from cfrl.errors import CfrlError, PreflightError
from cfrl.flight import paramio
from cfrl.flight.connection import DECK_PARAMS, Drone
from cfrl.flight.params import CONTROLLER_PARAM, ESTIMATOR_PARAM, MELLINGER, controller_name
from cfrl.flight.streams import PM_LOW_POWER, PM_SHUTDOWN, DroneStreams

KALMAN = 2
CONVERGED_SPREAD = 0.001
"""Estimator converged when max − min of each of the last 10 position variances is below this."""
CONVERGED_WINDOW = 10
RESET_PARAM = "kalman.resetEstimation"

SELFTEST_PARAM = "system.selftestPassed"
"""0 after a boot whose self test failed (``system.c`` ``systemTask``): among others the boot
after a firmware assert (``cfAssertNormalStartTest``).  The stabilizer never starts then, so
the drone answers its link but can never fly; without this check the first symptom would be an
estimator that never converges."""

# Supervisor bits (cflib.crazyflie.supervisor): refuse when any of these is set.
_SUPERVISOR_REFUSE = {5: "tumbled", 6: "locked (restart it)", 7: "crashed"}


@dataclass
class PreflightReport:
    """What preflight measured; ``checks`` is a readable line per check passed."""

    battery_v: float = float("nan")
    decks: list[str] = field(default_factory=list)
    controller: str = ""
    converge_s: float = float("nan")
    kalman_spread: list[float] = field(default_factory=list)
    checks: list[str] = field(default_factory=list)


def decks_present(drone: Drone) -> list[str]:
    """Names of the positioning decks the firmware reports (``deck.bcFlow2`` …)."""
    return [d for d, p in DECK_PARAMS.items()
            if paramio.has_param(drone, p) and int(paramio.cached(drone, p)) == 1]


def check_selftest(drone: Drone) -> None:
    """Refuse a drone whose power-on self test failed (read fresh: a reboot clears the cache)."""
    if not paramio.has_param(drone, SELFTEST_PARAM):
        return
    if int(paramio.read(drone, SELFTEST_PARAM)) == 0:
        raise PreflightError(f"the drone failed its power-on self test ({SELFTEST_PARAM} = 0, e.g. after a "
                             "firmware assert; its console says why): power-cycle it")


def check_supervisor(drone: Drone) -> None:
    """Refuse a tumbled, locked or crashed drone (supervisor port, protocol ≥ 12)."""
    if drone.protocol_version < 12:
        return
    bits = int(drone.cf.supervisor.read_bitfield())
    bad = [name for bit, name in _SUPERVISOR_REFUSE.items() if bits >> bit & 1]
    if bad:
        raise PreflightError(f"the supervisor reports the drone {', '.join(bad)}; refusing to fly")


def check_battery(streams: DroneStreams, limits: FlightLimits, report: PreflightReport,
                  timeout_s: float = 2.0) -> None:
    """Mean ``pm.vbat`` over the last second at or above ``limits.min_battery_v``."""
    deadline = time.monotonic() + timeout_s
    while len(streams.battery.host_t) < 3 and time.monotonic() < deadline:
        streams.drone.check_link()
        time.sleep(0.05)
    got = streams.battery_v()
    if got is None:
        raise PreflightError("no battery reading (pm.vbat) from the drone")
    v, state = got
    report.battery_v = v
    if state in (PM_LOW_POWER, PM_SHUTDOWN):
        raise PreflightError(f"the drone reports low power (pm.state {state}, {v:.2f} V); charge it")
    if v < limits.min_battery_v:
        raise PreflightError(f"battery {v:.2f} V is below the {limits.min_battery_v:.2f} V minimum; "
                             "charge or swap it")
    report.checks.append(f"battery {v:.2f} V")


def check_deck(drone: Drone, deck: str, report: PreflightReport) -> None:
    """The deck the test asks for is detected by the firmware."""
    report.decks = decks_present(drone)
    if deck == "none":
        report.checks.append("no positioning deck asked for")
        return
    if deck == "any":
        if not report.decks:
            raise PreflightError(f"the drone at {drone.uri} has no positioning deck (Flow or Lighthouse)")
        report.checks.append(f"{', '.join(report.decks)} deck present")
        return
    param = DECK_PARAMS[deck]
    if not paramio.has_param(drone, param):
        raise PreflightError(f"the firmware has no {param} parameter; cannot confirm the {deck} deck")
    present = int(paramio.read(drone, param)) == 1
    if not present:
        have = ", ".join(report.decks) or "none"
        raise PreflightError(f"--deck {deck} asked for, but the drone at {drone.uri} has no {deck} deck "
                             f"({param} = 0; decks present: {have})")
    report.checks.append(f"{deck} deck present")


def select_controller(drone: Drone, report: PreflightReport) -> None:
    """Select the Mellinger controller (``stabilizer.controller`` = 2) and verify it."""
    if not paramio.has_param(drone, CONTROLLER_PARAM):
        raise PreflightError(f"the firmware has no {CONTROLLER_PARAM} parameter")
    if int(paramio.read(drone, CONTROLLER_PARAM)) != MELLINGER:
        paramio.write(drone, CONTROLLER_PARAM, MELLINGER)
    now = int(paramio.read(drone, CONTROLLER_PARAM))
    if now != MELLINGER:
        raise PreflightError(f"could not select the Mellinger controller ({CONTROLLER_PARAM} reads "
                             f"{now}, {controller_name(now)})")
    report.controller = controller_name(now)
    report.checks.append("Mellinger controller selected")


def reset_and_converge(drone: Drone, streams: DroneStreams, limits: FlightLimits,
                       report: PreflightReport) -> None:
    """Select Kalman, reset it and wait until its position variances settle."""
    if paramio.has_param(drone, ESTIMATOR_PARAM) and int(paramio.read(drone, ESTIMATOR_PARAM)) != KALMAN:
        paramio.write(drone, ESTIMATOR_PARAM, KALMAN)
        if int(paramio.read(drone, ESTIMATOR_PARAM)) != KALMAN:
            raise PreflightError("could not select the Kalman estimator")
    if not paramio.has_param(drone, RESET_PARAM):
        raise PreflightError(f"the firmware has no {RESET_PARAM} parameter")
    streams.start_kalman()
    paramio.write(drone, RESET_PARAM, 1)
    time.sleep(0.1)
    paramio.write(drone, RESET_PARAM, 0)
    streams.clear_kalman()  # judge only samples taken after the reset
    t0 = time.monotonic()
    deadline = t0 + limits.converge_timeout_s
    spread = None
    while time.monotonic() < deadline:
        drone.check_link()
        spread = streams.kalman_spread(CONVERGED_WINDOW)
        if spread is not None and float(spread.max()) < CONVERGED_SPREAD:
            report.converge_s = time.monotonic() - t0
            report.kalman_spread = [float(s) for s in spread]
            report.checks.append(f"estimator converged in {report.converge_s:.1f} s")
            return
        time.sleep(0.02)
    if spread is None:
        raise PreflightError(f"no estimator variances (kalman.varP*) within {limits.converge_timeout_s:g} s")
    raise PreflightError(
        f"the position estimator did not converge within {limits.converge_timeout_s:g} s "
        f"(spread of the last {CONVERGED_WINDOW} variances x {spread[0]:.2g}, y {spread[1]:.2g}, "
        f"z {spread[2]:.2g}; needs < {CONVERGED_SPREAD:g}); check the deck and the room")


def run_preflight(drone: Drone, streams: DroneStreams, limits: FlightLimits, deck: str, *,
                  select: Callable[[PreflightReport], None] | None = None) -> PreflightReport:
    """Every check in order; ``select`` replaces the plain controller selection (a verified
    gain push selects the controller itself).  Raises :class:`PreflightError` on the first
    failure."""
    report = PreflightReport()
    try:
        check_selftest(drone)
        check_supervisor(drone)
        check_battery(streams, limits, report)
        check_deck(drone, deck, report)
        (select or (lambda r: select_controller(drone, r)))(report)
        reset_and_converge(drone, streams, limits, report)
    except PreflightError:
        raise
    except CfrlError as exc:
        raise type(exc)(f"preflight: {exc}") from exc
    return report
