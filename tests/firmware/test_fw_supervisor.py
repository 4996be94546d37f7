"""The supervisor's state machine: arming, watchdog, emergency stop, tumble and crash."""

from __future__ import annotations

from cfrl.firmware.supervisor import Supervisor, SupState

LEVEL = (0.0, 0.0, 1.0)


def run(sup: Supervisor, start: int, stop: int, acc=LEVEL, motors=False, age=lambda t: 0):
    for t in range(start, stop, 40):
        sup.update(t, acc, motors, age(t), False, True, False)
    return sup.state


def test_cf2x_auto_arms_and_is_ready_to_fly() -> None:
    sup = Supervisor()
    assert run(sup, 0, 200) == SupState.READY_TO_FLY
    assert sup.armed and sup.can_fly and sup.motors_allowed
    assert sup.info & 0b1110 == 0b1110  # armed, auto-armed, can fly
    assert sup.request_arming(True)  # already armed: accepted


def test_watchdog_levels_out_at_500_ms_then_stops_and_locks_at_2000_ms() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    assert run(sup, 200, 1000, motors=True) == SupState.FLYING
    last = 1000
    assert run(sup, 1000, 1500, motors=True, age=lambda t: t - last) == SupState.FLYING
    assert run(sup, 1500, 1560, motors=True, age=lambda t: t - last) == SupState.WARNING_LEVEL_OUT
    assert sup.override_mode() == "level"
    run(sup, 1560, 3120, motors=True, age=lambda t: t - last)
    assert sup.state == SupState.LOCKED and sup.override_mode() == "stop"
    assert not sup.motors_allowed and sup.info & (1 << 6)
    states = [s for _, s in sup.transitions]
    assert SupState.EXCEPT_FREE_FALL in states
    when = dict((s, t) for t, s in sup.transitions)
    assert 2000 < when[SupState.EXCEPT_FREE_FALL] - last <= 2040


def test_emergency_stop_locks_even_on_the_ground() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    sup.emergency_stop = True
    assert run(sup, 200, 400) == SupState.LOCKED
    assert not sup.can_fly


def test_emergency_watchdog_must_be_fed() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    sup.emergency_watchdog_ms = 200
    assert run(sup, 200, 1160) == SupState.READY_TO_FLY
    assert run(sup, 1160, 1400) == SupState.LOCKED


def test_tumble_in_flight_is_a_crash_that_cuts_motors_until_recovered() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    run(sup, 200, 600, motors=True)
    assert run(sup, 600, 1000, acc=(0.0, 0.0, -1.0), motors=True) == SupState.CRASHED
    assert sup.crashed and sup.tumbled and sup.override_mode() == "stop"
    assert sup.info & (1 << 7) and sup.info & (1 << 5)
    assert not sup.request_crash_recovery()  # still upside down
    run(sup, 1000, 1200, acc=LEVEL)
    assert sup.request_crash_recovery() and not sup.crashed
    run(sup, 1200, 1600)
    assert sup.can_fly and sup.motors_allowed


def test_tilt_is_tolerated_for_a_second() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    run(sup, 200, 400, motors=True)
    assert run(sup, 400, 1200, acc=(0.0, 0.9, 0.4), motors=True) == SupState.FLYING
    assert run(sup, 1200, 1600, acc=(0.0, 0.9, 0.4), motors=True) == SupState.CRASHED


def test_landing_returns_to_ready_after_the_timeouts() -> None:
    sup = Supervisor()
    run(sup, 0, 200)
    run(sup, 200, 1000, motors=True)
    assert run(sup, 1000, 3200) == SupState.LANDED  # 2 s without thrust
    assert run(sup, 3200, 6800) == SupState.READY_TO_FLY  # 3 s landed, reset, re-armed
