"""The high-level planner's 7th-order moves and state machine, and the port-8 commands."""

from __future__ import annotations

import errno
import math
import struct

import numpy as np
import pytest

from cfrl.firmware.crtp import Packet
from cfrl.firmware.hlc import HighLevelCommander
from cfrl.firmware.planner import Move, Planner, PlanState, TrajPoint, flat_rates


def test_move_matches_both_ends_with_zero_jerk() -> None:
    p0, v0, a0 = np.array([0, 1, 0.2, 0.1]), np.array([0.3, 0, -0.1, 0]), np.array([0, 0.5, 0, 0])
    p1, z = np.array([1.0, -1.0, 0.8, 1.0]), np.zeros(4)
    m = Move.plan(p0, v0, a0, p1, z, z, 2.0, t_begin=10.0)
    p, v, a, j = m.eval(10.0)
    assert p == pytest.approx(p0) and v == pytest.approx(v0) and a == pytest.approx(a0, abs=1e-12)
    assert j == pytest.approx(z, abs=1e-9)
    p, v, a, j = m.eval(12.0 - 1e-9)
    assert p == pytest.approx(p1, abs=1e-6) and v == pytest.approx(z, abs=1e-6)
    assert a == pytest.approx(z, abs=1e-4) and j == pytest.approx(z, abs=1e-2)
    p, v, _, _ = m.eval(20.0)  # past the end: at the goal, at rest
    assert p == pytest.approx(p1) and v == pytest.approx(z)
    # velocity is the derivative of position
    t, h = 10.7, 1e-6
    assert (m.eval(t + h)[0] - m.eval(t - h)[0]) / (2 * h) == pytest.approx(m.eval(t)[1], abs=1e-5)


def test_takeoff_rises_smoothly_and_monotonically() -> None:
    pl = Planner()
    assert pl.takeoff(np.zeros(3), 0.0, 0.5, 0.0, 2.0, t=0.0) == 0
    assert pl.takeoff(np.zeros(3), 0.0, 0.5, 0.0, 2.0, t=0.0) == 1  # only from stopped
    zs = [pl.current(t).pos[2] for t in np.linspace(0, 2, 41)]
    assert zs[0] == pytest.approx(0.0) and zs[-1] == pytest.approx(0.5)
    assert all(b >= a - 1e-12 for a, b in zip(zs, zs[1:], strict=False))
    assert pl.state == PlanState.FLYING


def test_landing_ends_in_idle_so_the_motors_stop() -> None:
    pl = Planner()
    pl.land(np.array([0, 0, 0.5]), 0.0, 0.0, 0.0, 1.0, t=0.0)
    assert pl.current(0.5).pos[2] == pytest.approx(0.25)
    pt = pl.current(1.01)
    assert pt.pos[2] == pytest.approx(0.0) and pl.state == PlanState.IDLE
    assert pl.current(1.02) is None


def test_go_to_yaw_takes_the_short_way_and_relative_goals_add() -> None:
    pl = Planner()
    start = TrajPoint(pos=np.array([1.0, 0, 0.5]), vel=np.zeros(3), acc=np.zeros(3),
                      yaw=math.radians(170))
    pl.go_to(start, relative=True, linear=False, goal=np.array([0.5, 0, 0]),
             goal_yaw=math.radians(20), duration=1.0, t=0.0)
    end = pl.current(1.0)
    assert end.pos == pytest.approx([1.5, 0, 0.5])
    assert end.yaw == pytest.approx(math.radians(190))  # 170 + 20, not back through 0


def test_flatness_rates_of_a_level_hover_are_zero_and_follow_yaw_rate() -> None:
    assert flat_rates(np.zeros(3), np.zeros(3), 0.3, 0.2) == pytest.approx([0, 0, 0.2])
    # a sideways jerk at hover makes the drone roll
    assert abs(flat_rates(np.zeros(3), np.array([0, 1.0, 0]), 0.0, 0.0)[0]) > 0.05


def test_commands_are_answered_and_refused_when_blocked() -> None:
    hl = HighLevelCommander()
    r = hl.handle(Packet(8, 0, struct.pack("<BBff?f", 7, 0, 0.5, 0.0, False, 2.0)), t=1.0)
    assert r.data == bytes((7, 0, 0, 0))
    assert hl.active and hl.planner.move.duration == 2.0
    assert hl.handle(Packet(8, 0, b"\x07\x00"), t=1.0).data[3] == errno.ENOEXEC  # truncated
    assert hl.handle(Packet(8, 0, b"\x05\x00\x00\x00"), t=1.0).data[3] == errno.ENOEXEC
    hl.block(True)
    assert hl.planner.stopped
    r = hl.handle(Packet(8, 0, struct.pack("<BBff?f", 7, 0, 0.5, 0.0, False, 2.0)), t=2.0)
    assert r.data[3] == errno.EBUSY
    assert hl.handle(Packet(8, 0, struct.pack("<BB", 3, 0)), t=2.0).data[3] == 0
    hl.block(False)
    # group masks: a command for another group is accepted and ignored
    hl.group_mask = 0b01
    hl.handle(Packet(8, 0, struct.pack("<BBff?f", 7, 0b10, 0.5, 0.0, False, 2.0)), t=3.0)
    assert hl.planner.stopped


def test_stopped_commander_outputs_the_zero_setpoint_and_remembers_the_state() -> None:
    hl = HighLevelCommander()
    sp = hl.setpoint(0.0, np.array([0.2, 0.1, 0.0]), np.zeros(3), 0.5)
    assert sp.thrust == 0.0 and sp.mode_z == 0
    hl.handle(Packet(8, 0, struct.pack("<BBff?f", 7, 0, 0.5, 0.0, True, 1.0)), t=0.0)
    sp = hl.setpoint(1.0, np.zeros(3), np.zeros(3), 0.0)
    assert sp.pos == pytest.approx([0.2, 0.1, 0.5]) and sp.yaw == pytest.approx(math.degrees(0.5))


def test_flat_rates_cross_product_is_numpys_to_the_bit():
    from cfrl.firmware.planner import _cross3

    rng = np.random.default_rng(5)
    for i in range(2000):
        a, b = rng.normal(size=3) * (1e8 if i % 3 else 1e-8), rng.normal(size=3)
        if i % 100 == 0:
            b[1] = np.nan
        assert np.array_equal(_cross3(a, b), np.cross(a, b), equal_nan=True)
