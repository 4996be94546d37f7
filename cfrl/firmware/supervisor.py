"""The supervisor: arming, flight state, watchdog, tumble and crash handling (``supervisor.c``).

A state machine updated at 25 Hz from condition bits, with the firmware's transitions:

- power-on → pre-flight checks passed → (auto-arming on a CF2.x, which needs no arming
  command) arming → ready to fly → flying once a motor runs above idle → landed when no
  motor has for 2 s → reset → pre-flight checks (3 s after landing);
- flying with no setpoint for 500 ms → level out (warning state, x/y released, roll and pitch
  0, z kept); 2000 ms → free-fall exception: motors off, then locked (reboot required);
- emergency stop (supervisor or localization port, ``stabilizer.stop``, or a missed
  emergency-stop watchdog) → exception → locked;
- tumbled (body z acceleration under 0.5 g for 1 s, or under −0.2 g for 0.1 s; crash
  detection above ``supervisor.crashDetectGs`` when set) while flying → crashed: motors
  off until a crash-recovery request when no longer tumbled.  As on a real drone the
  accelerometer reads the thrust in the air, so a tumble shows once the drone lies tilted or
  upside down (the pybullet floor lets it tip over; the numpy floor sets a landed drone level)
  or, with crash detection on, as the spike of an impact.

:attr:`Supervisor.info` is the status bitfield of CRTP port 9 (bit 0 can be armed, 1 armed,
2 auto-armed, 3 can fly, 4 flying, 5 tumbled, 6 locked, 7 crashed, 8 high-level commander
active, 9 its trajectory finished, 10 it is disabled).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum


class SupState(IntEnum):
    NOT_INITIALIZED = 0
    PRE_FLIGHT_CHECKS_NOT_PASSED = 1
    PRE_FLIGHT_CHECKS_PASSED = 2
    ARMING = 3
    READY_TO_FLY = 4
    FLYING = 5
    LANDED = 6
    RESET = 7
    WARNING_LEVEL_OUT = 8
    EXCEPT_FREE_FALL = 9
    LOCKED = 10
    CRASHED = 11


# condition bits
ARMED = 1 << 0
IS_FLYING = 1 << 1
IS_TUMBLED = 1 << 2
WDT_WARNING = 1 << 3
WDT_TIMEOUT = 1 << 4
EMERGENCY_STOP = 1 << 5
CRASHED = 1 << 6
PREFLIGHT_TIMEOUT = 1 << 7
LANDING_TIMEOUT = 1 << 8
RPM_AT_ARMING_VALID = 1 << 10
SPINUP_TIMEOUT = 1 << 11

RATE_HZ = 25
WDT_STABILIZE_MS = 500
WDT_SHUTDOWN_MS = 2000
FLYING_HYSTERESIS_MS = 2000
EMERGENCY_WATCHDOG_MS = 1000
TILT_ACC_Z = 0.5
TILT_TIME_MS = 1000
UPSIDE_DOWN_ACC_Z = -0.2
UPSIDE_DOWN_TIME_MS = 100
FREE_FALL_ACC = 0.1

_CAN_FLY = (SupState.READY_TO_FLY, SupState.FLYING, SupState.WARNING_LEVEL_OUT,
            SupState.LANDED)
_ARM_KEEPING = (SupState.ARMING,) + _CAN_FLY


@dataclass
class SupervisorConfig:
    """The ``supervisor`` parameters: timeouts ms, tumble check on/off, crash Gs (0 = off)."""

    preflight_timeout_ms: int = 30000
    landed_timeout_ms: int = 3000
    spinup_timeout_ms: int = 2000
    tumble_check: bool = True
    crash_detect_gs: float = 0.0


@dataclass(frozen=True)
class Transition:
    to: SupState
    triggers: int = 0
    negated: int = 0
    combine: str = "all"   # all | any | always | never
    blockers: int = 0
    block_combine: str = "never"   # never | any


def _met(cond: int, req: int, neg: int, combine: str) -> bool:
    if combine == "always":
        return True
    if combine == "never":
        return False
    all_set = (~cond & req) == 0 and (cond & neg) == 0
    if combine == "all":
        return all_set
    return (cond & req) != 0 or (~cond & neg) != 0


S = SupState
TRANSITIONS: dict[SupState, tuple[Transition, ...]] = {
    S.NOT_INITIALIZED: (Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, combine="always"),),
    S.PRE_FLIGHT_CHECKS_NOT_PASSED: (
        Transition(S.EXCEPT_FREE_FALL, EMERGENCY_STOP, combine="any"),
        Transition(S.PRE_FLIGHT_CHECKS_PASSED, combine="always", blockers=IS_TUMBLED,
                   block_combine="any"),
    ),
    S.PRE_FLIGHT_CHECKS_PASSED: (
        Transition(S.EXCEPT_FREE_FALL, EMERGENCY_STOP, combine="any"),
        Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, IS_TUMBLED, combine="any"),
        Transition(S.ARMING, ARMED, combine="all", blockers=IS_TUMBLED, block_combine="any"),
    ),
    S.ARMING: (
        Transition(S.EXCEPT_FREE_FALL, EMERGENCY_STOP, combine="any"),
        Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, IS_TUMBLED | SPINUP_TIMEOUT, ARMED, "any"),
        Transition(S.READY_TO_FLY, RPM_AT_ARMING_VALID, combine="all"),
    ),
    S.READY_TO_FLY: (
        Transition(S.EXCEPT_FREE_FALL, EMERGENCY_STOP, combine="any"),
        Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, IS_TUMBLED | PREFLIGHT_TIMEOUT, ARMED, "any"),
        Transition(S.FLYING, IS_FLYING, combine="all"),
    ),
    S.FLYING: (
        Transition(S.EXCEPT_FREE_FALL, WDT_TIMEOUT | EMERGENCY_STOP, combine="any"),
        Transition(S.CRASHED, IS_TUMBLED, combine="any"),
        Transition(S.RESET, 0, ARMED, "all"),
        Transition(S.WARNING_LEVEL_OUT, WDT_WARNING, combine="all"),
        Transition(S.LANDED, 0, IS_FLYING, "all"),
    ),
    S.LANDED: (
        Transition(S.RESET, LANDING_TIMEOUT, ARMED, "any"),
        Transition(S.FLYING, IS_FLYING, combine="all"),
    ),
    S.RESET: (Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, combine="always"),),
    S.WARNING_LEVEL_OUT: (
        Transition(S.EXCEPT_FREE_FALL, WDT_TIMEOUT | IS_TUMBLED | EMERGENCY_STOP, combine="any"),
        Transition(S.FLYING, 0, WDT_WARNING | WDT_TIMEOUT, "all"),
    ),
    S.EXCEPT_FREE_FALL: (Transition(S.LOCKED, combine="always"),),
    S.LOCKED: (),
    S.CRASHED: (
        Transition(S.PRE_FLIGHT_CHECKS_NOT_PASSED, 0, CRASHED | IS_TUMBLED, "all"),
        Transition(S.LOCKED, EMERGENCY_STOP, combine="all"),
    ),
}


def next_state(state: SupState, cond: int) -> SupState:
    """The supervisor's state after one update with condition bits ``cond``."""
    for tr in TRANSITIONS[state]:
        if _met(cond, tr.triggers, tr.negated, tr.combine) and not _met(
                cond, tr.blockers, 0, tr.block_combine):
            return tr.to
    return state


class Supervisor:
    """One drone's supervisor (CF2.x: auto-arming, no motor RPM feedback)."""

    AUTO_ARMING = True

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.config = config or SupervisorConfig()
        self.state = SupState.NOT_INITIALIZED
        self.armed = False
        self.crashed = False
        self.tumbled = False
        self.emergency_stop = False
        self.param_stop = False
        self.emergency_watchdog_ms: int | None = None
        self.tumble_start_ms: int | None = None
        self.latest_thrust_ms: int | None = None
        self.latest_arming_ms = 0
        self.latest_landing_ms: int | None = None
        self.arming_start_ms: int | None = None
        self.acc_norm = 1.0
        self.info = 0
        self.transitions: list[tuple[int, SupState]] = []
        """(ms, new state) of the last 100 changes, for the console and for tests."""

    # -- requests from CRTP ------------------------------------------------------------
    @property
    def can_arm(self) -> bool:
        return self.state == SupState.PRE_FLIGHT_CHECKS_PASSED

    def request_arming(self, do_arm: bool) -> bool:
        """``supervisorRequestArming``: True when the request is accepted."""
        if do_arm == self.armed:
            return True
        if do_arm and not self.can_arm:
            return False
        self.armed = do_arm
        return True

    def request_crash_recovery(self) -> bool:
        """``supervisorRequestCrashRecovery(true)``."""
        if not self.crashed:
            return True
        if not self.tumbled:
            self.crashed = False
            return True
        return False

    # -- queries -----------------------------------------------------------------------
    @property
    def can_fly(self) -> bool:
        return self.state in _CAN_FLY

    @property
    def is_flying(self) -> bool:
        return self.state in (SupState.FLYING, SupState.WARNING_LEVEL_OUT)

    @property
    def locked(self) -> bool:
        return self.state == SupState.LOCKED

    @property
    def motors_allowed(self) -> bool:
        """Whether the motors may run at all (armed and in a flying-capable state)."""
        return self.armed and self.state in _ARM_KEEPING

    # -- the 25 Hz update --------------------------------------------------------------
    def _tumble(self, acc_g: tuple[float, float, float], peak_g: float | None, now: int) -> bool:
        ax, ay, az = acc_g
        self.acc_norm = math.sqrt(ax * ax + ay * ay + az * az)
        gs = self.config.crash_detect_gs
        peak = self.acc_norm if peak_g is None else peak_g
        if gs > 0.0 and abs(peak - 1.0) > gs:
            return True
        if abs(ax) < FREE_FALL_ACC and abs(ay) < FREE_FALL_ACC and abs(az) < FREE_FALL_ACC:
            self.tumble_start_ms = None  # free fall is a valid flight mode
        if az < TILT_ACC_Z:
            if self.tumble_start_ms is None:
                self.tumble_start_ms = now
            held = now - self.tumble_start_ms
            if az < UPSIDE_DOWN_ACC_Z and held > UPSIDE_DOWN_TIME_MS:
                return True
            return held > TILT_TIME_MS
        self.tumble_start_ms = None
        return False

    def update(self, now: int, acc_g: tuple[float, float, float], motors_over_idle: bool,
               setpoint_age_ms: int, hl_active: bool, hl_finished: bool,
               hl_disabled: bool, peak_g: float | None = None) -> SupState:
        """One update at onboard time ``now`` (ms): body acceleration in g, whether a motor
        runs above idle, age of the commander's setpoint; returns the new state.

        ``peak_g`` is the acceleration norm furthest from 1 g since the last update, for the
        crash check: a real impact rings the accelerometer for many samples, the simulation's
        rigid floor stops the drone within one physics step."""
        c = RPM_AT_ARMING_VALID  # no RPM feedback on brushed CF2.x motors: always valid
        if self.armed:
            c |= ARMED
        if motors_over_idle:
            self.latest_thrust_ms = now
        if self.latest_thrust_ms is not None and now - self.latest_thrust_ms < FLYING_HYSTERESIS_MS:
            c |= IS_FLYING
        tumbled = self._tumble(acc_g, peak_g, now)
        if tumbled and self.config.tumble_check:
            c |= IS_TUMBLED
        if setpoint_age_ms > WDT_STABILIZE_MS:
            c |= WDT_WARNING
        if setpoint_age_ms > WDT_SHUTDOWN_MS:
            c |= WDT_TIMEOUT
        if self.emergency_stop or self.param_stop or (
                self.emergency_watchdog_ms is not None
                and now >= self.emergency_watchdog_ms + EMERGENCY_WATCHDOG_MS):
            c |= EMERGENCY_STOP
        if self.crashed:
            c |= CRASHED
        if self.state == SupState.READY_TO_FLY and \
                now - self.latest_arming_ms > self.config.preflight_timeout_ms:
            c |= PREFLIGHT_TIMEOUT
        if self.latest_landing_ms is not None and \
                now - self.latest_landing_ms > self.config.landed_timeout_ms:
            c |= LANDING_TIMEOUT
        if self.state == SupState.ARMING and self.arming_start_ms is not None and \
                now - self.arming_start_ms > self.config.spinup_timeout_ms:
            c |= SPINUP_TIMEOUT

        new = next_state(self.state, c)
        if new != self.state:
            self._enter(new, now)
        self.tumbled = (c & IS_TUMBLED) != 0
        self._update_info(hl_active, hl_finished, hl_disabled)
        return self.state

    def _enter(self, new: SupState, now: int) -> None:
        self.state = new
        self.transitions.append((now, new))
        del self.transitions[:-100]
        self.arming_start_ms = now if new == SupState.ARMING else None
        if new == SupState.READY_TO_FLY:
            self.latest_arming_ms = now
        if new == SupState.LANDED:
            self.latest_landing_ms = now
        if new == SupState.CRASHED:
            self.crashed = True
        if new not in _ARM_KEEPING:
            self.armed = False
        if self.AUTO_ARMING and new == SupState.PRE_FLIGHT_CHECKS_PASSED:
            self.armed = True

    def _update_info(self, hl_active: bool, hl_finished: bool, hl_disabled: bool) -> None:
        bits = 0
        for cond, bit in ((self.can_arm, 0), (self.armed, 1), (self.AUTO_ARMING, 2),
                          (self.can_fly, 3), (self.is_flying, 4), (self.tumbled, 5),
                          (self.locked, 6), (self.crashed, 7), (hl_active, 8),
                          (hl_finished, 9), (hl_disabled, 10)):
            if cond:
                bits |= 1 << bit
        self.info = bits

    def override_mode(self) -> str:
        """How the setpoint is overridden in the current state: ``none``, ``level`` (level
        out, keep z) or ``stop`` (the all-zero setpoint)."""
        if self.state in (SupState.ARMING, SupState.READY_TO_FLY, SupState.LANDED,
                          SupState.FLYING):
            return "none"
        if self.state == SupState.WARNING_LEVEL_OUT:
            return "level"
        return "stop"
