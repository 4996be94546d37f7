"""pure-rl's motor commands: at most one tick's writes in flight, so none reaches the motors
late (cfrl.flight.lowlevel_loop.MotorWrites)."""

from __future__ import annotations

from typing import Any

import numpy as np

from cfrl.flight.lowlevel_loop import MotorWrites


class _Param:
    """cflib's Param as the loop uses it: writes queued in order, echoes reported through the
    update callbacks once the firmware answers (here: when the test says so)."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, str]] = []
        self.callbacks: list[Any] = []

    def add_update_callback(self, group: str, name: str, cb: Any) -> None:
        assert (group, name) == ("motorPowerSet", "m4")
        self.callbacks.append(cb)

    def remove_update_callback(self, group: str, name: str, cb: Any) -> None:
        self.callbacks.remove(cb)

    def set_value(self, name: str, value: str) -> None:
        self.sent.append((name, value))

    def echo_m4(self) -> None:
        for cb in list(self.callbacks):
            cb("motorPowerSet.m4", self.sent[-1][1])


class _Session:
    def __init__(self) -> None:
        self.cf = type("Cf", (), {})()
        self.cf.param = _Param()


def test_a_tick_is_not_queued_behind_one_still_in_flight() -> None:
    s = _Session()
    w = MotorWrites(s)
    assert w.offer(np.array([1, 2, 3, 4]))
    assert [n for n, _ in s.cf.param.sent] == [f"motorPowerSet.m{k}" for k in range(1, 5)]
    # no echo yet: the next two ticks keep the motors on the first commands
    assert not w.offer(np.array([5, 6, 7, 8])) and not w.offer(np.array([9, 9, 9, 9]))
    assert len(s.cf.param.sent) == 4 and w.skipped == 2
    # m4 echoed: the next tick's commands (the newest, not the skipped ones) go out
    s.cf.param.echo_m4()
    assert w.offer(np.array([10, 11, 12, 13]))
    assert [v for _, v in s.cf.param.sent[4:]] == ["10", "11", "12", "13"]
    w.close()
    assert s.cf.param.callbacks == []
