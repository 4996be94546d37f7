"""Uploaded trajectories as pptraj.c / pptraj_compressed.c evaluate them; expectations are
the polynomials and Bézier curves themselves, evaluated here by numpy."""

import math
import struct

import numpy as np
import pytest

from cfrl.firmware.crtp import PORT_SETPOINT_HL, Packet
from cfrl.firmware.hlc import HighLevelCommander
from cfrl.firmware.pptraj import Compressed, Piecewise

RNG = np.random.default_rng(3)
PIECES = [RNG.normal(0, 0.3, (4, 8)) for _ in range(3)]
DURS = [0.8, 1.1, 0.6]


def _memory() -> bytes:
    return b"".join(struct.pack("<33f", *c.reshape(-1), d) for c, d in zip(PIECES, DURS, strict=True))


def _poly(c: np.ndarray, t: float) -> np.ndarray:
    return np.array([np.polyval(row[::-1], t) for row in c])


def test_poly4d_pieces_chain_in_time():
    tr = Piecewise.from_memory(_memory(), 0, 3, t_begin=10.0, timescale=1.0, reversed_=False)
    c32 = [np.array(struct.unpack("<32f", struct.pack("<32f", *c.reshape(-1)))).reshape(4, 8)
           for c in PIECES]
    np.testing.assert_allclose(tr.eval(10.5)[0], _poly(c32[0], 0.5), atol=1e-9)
    np.testing.assert_allclose(tr.eval(10.0 + 0.8 + 0.3)[0], _poly(c32[1], 0.3), rtol=1e-6,
                               atol=1e-6)
    # past the end: the last piece's end point, at rest
    p, v, a, _ = tr.eval(20.0)
    np.testing.assert_allclose(p, _poly(c32[2], float(np.float32(0.6))), atol=1e-6)
    assert not v.any() and not a.any()
    assert tr.finished(10.0 + sum(DURS) + 1e-6) and not tr.finished(10.0 + sum(DURS) - 0.01)


def test_time_scale_stretches_and_reversal_runs_backwards():
    slow = Piecewise.from_memory(_memory(), 0, 3, 0.0, timescale=2.0, reversed_=False)
    fast = Piecewise.from_memory(_memory(), 0, 3, 0.0, timescale=1.0, reversed_=False)
    for t in (0.1, 0.9, 1.7, 2.4):
        np.testing.assert_allclose(slow.eval(2 * t)[0], fast.eval(t)[0], atol=1e-9)
        # velocities halve when twice as slow
        np.testing.assert_allclose(slow.eval(2 * t)[1], fast.eval(t)[1] / 2, atol=1e-9)
    back = Piecewise.from_memory(_memory(), 0, 3, 0.0, timescale=1.0, reversed_=True)
    total = sum(DURS)
    for t in (0.05, 0.7, 1.3, 2.2):
        np.testing.assert_allclose(back.eval(t)[0], fast.eval(total - t)[0], atol=1e-5)
        np.testing.assert_allclose(back.eval(t)[1], -fast.eval(total - t)[1], atol=1e-5)


def _hl(cmd: int, fmt: str, *args) -> Packet:
    return Packet(PORT_SETPOINT_HL, 0, bytes((cmd,)) + struct.pack(fmt, *args))


def test_start_relative_with_relative_yaw_turns_and_shifts_it():
    hlc = HighLevelCommander()
    line = np.zeros((4, 8))
    line[0, 1] = 1.0  # x = t
    hlc.traj_memory.write(0, struct.pack("<33f", *line.reshape(-1), 2.0))
    assert hlc.handle(_hl(6, "<BBBIB", 2, 1, 0, 0, 1), 0.0).data[3] == 0
    hlc.tell_state(np.array([1.0, 2.0, 0.5]), np.zeros(3), math.pi / 2)
    assert hlc.handle(_hl(13, "<BBBBBf", 0, 1, 1, 0, 2, 1.0), 5.0).data[3] == 0
    p = hlc.planner.current(6.0).pos
    # starts at the drone, heading its way (yaw π/2: +x of the trajectory becomes +y)
    np.testing.assert_allclose(p, [1.0, 3.0, 0.5], atol=1e-9)
    # an undefined id is ignored; compressed with a time scale is refused (ENOEXEC)
    assert hlc.handle(_hl(13, "<BBBBBf", 0, 0, 0, 0, 7, 1.0), 6.0).data[3] == 0
    hlc.handle(_hl(6, "<BBBIB", 3, 1, 1, 0, 0), 6.0)
    assert hlc.handle(_hl(13, "<BBBBBf", 0, 0, 0, 0, 3, 2.0), 6.0).data[3] == 8
    # ids 0-30: crtp_commander_high_level.h:49 NUM_TRAJECTORY_DEFINITIONS 31, .c:815-817
    assert hlc.handle(_hl(6, "<BBBIB", 30, 1, 0, 0, 1), 6.0).data[3] == 0
    assert hlc.handle(_hl(6, "<BBBIB", 31, 1, 0, 0, 1), 6.0).data[3] == 8


@pytest.mark.parametrize("n", [0, 1, 3, 7])
def test_compressed_segments_are_bezier_curves(n: int):
    pts_mm = [int(v) for v in RNG.integers(-800, 800, n)]
    start = (100, -200, 1000, 900)  # mm, mm, mm, 0.1°
    types = {0: 0, 1: 1, 3: 2, 7: 3}[n]
    seg = struct.pack("<BH", types, 1500) + struct.pack(f"<{n}h", *pts_mm)
    mem = struct.pack("<4h", *start) + seg + bytes(3)  # a zero-duration segment ends it
    tr = Compressed.from_memory(mem, 0, t_begin=0.0)
    ctrl = [0.1] + [v / 1000.0 for v in pts_mm]
    for t in (0.0, 0.4, 1.1, 1.499):
        s = t / 1.5
        d = len(ctrl) - 1
        bern = sum(ctrl[i] * math.comb(d, i) * s ** i * (1 - s) ** (d - i) for i in range(d + 1))
        p = tr.eval(t)[0]
        assert p[0] == pytest.approx(bern, abs=1e-9)
        assert p[1:3] == pytest.approx([-0.2, 1.0]) and p[3] == pytest.approx(math.radians(90))
    assert tr.duration == pytest.approx(1.5) and tr.finished(1.5)
    assert tr.eval(9.0)[0][0] == pytest.approx(ctrl[-1], abs=1e-9)
