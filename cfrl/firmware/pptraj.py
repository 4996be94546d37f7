"""Uploaded trajectories: the trajectory memory and its two formats (``pptraj.c``,
``pptraj_compressed.c``, ``crtp_commander_high_level.c``).

The trajectory memory (type 0x12) is 4096 bytes that a client fills through the memory port;
``define_trajectory`` then names a region of it (location 1 "memory", type 0 poly4d or 1
compressed, offset, number of pieces) under an id 0–9, and ``start_trajectory`` flies it.

- poly4d: pieces of 33 little-endian floats: 8 coefficients (t⁰…t⁷, t in seconds from the
  piece's start) for x, y, z (m) and yaw (rad), then the duration (s).  A time scale s
  stretches every piece (coefficient k divided by sᵏ, duration × s); reversed flies the
  pieces backwards.  Relative position shifts the whole trajectory so it starts where the
  drone is; relative yaw also turns it (about z) by the shortest angle from its start yaw
  to the current yaw.  Past the end the last point is held at rest.
- compressed: a start point (x, y, z in mm, yaw in 0.1°, int16 each) then segments
  ``[types:u8, duration_ms:u16, control points…]``; each axis is a Bézier curve of 0, 1, 3 or
  7 stored control points (types 0–3, two bits per axis: x, y, z, yaw) whose first control
  point is the previous segment's end.  A segment of duration 0 ends it.  Only relative
  position, no time scale and no reversal (otherwise ENOEXEC), as the firmware.

Evaluation gives position, velocity, acceleration and jerk per axis (x, y, z, yaw) at an
onboard time, as :class:`~cfrl.firmware.planner.Move` does, so the planner flies either.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from cfrl.firmware.memory import TYPE_TRAJ

MEMORY_SIZE = 4096
LOCATION_MEM = 1
TYPE_POLY4D = 0
TYPE_POLY4D_COMPRESSED = 1
PIECE = struct.Struct("<33f")
DISTANCE_SCALE = 1000.0
ANGLE_SCALE = 1800.0 / math.pi
_CONTROL_POINTS = (0, 1, 3, 7)
_DEG = 8  # coefficients per axis


class TrajectoryMemory:
    """The 4096-byte trajectory memory (type 0x12), zero at power-on."""

    type = TYPE_TRAJ

    def __init__(self) -> None:
        self.data = bytearray(MEMORY_SIZE)

    @property
    def size(self) -> int:
        return MEMORY_SIZE

    def serial(self) -> bytes:
        return b""

    def read(self, addr: int, length: int) -> bytes | None:
        if addr + length > MEMORY_SIZE:
            return None
        return bytes(self.data[addr:addr + length])

    def write(self, addr: int, data: bytes) -> bool:
        if addr + len(data) > MEMORY_SIZE:
            return False
        self.data[addr:addr + len(data)] = data
        return True


@dataclass(frozen=True)
class Definition:
    """``trajectoryDescription``: where a trajectory lies in memory and in which format."""

    location: int
    kind: int
    offset: int
    n_pieces: int


def _derivs(c: np.ndarray, t: float) -> list[np.ndarray]:
    """Value and first three derivatives at ``t`` of polynomials ``c`` (rows, t⁰ first)."""
    out = []
    for d in range(4):
        basis = np.array([math.perm(k, d) * t ** (k - d) if k >= d else 0.0
                          for k in range(_DEG)])
        out.append(c @ basis)
    return out


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def normalize_radians(a: float) -> float:
    """Into (−π, π], as ``normalize_radians``."""
    return math.atan2(math.sin(a), math.cos(a))


def _zero_higher(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    z = np.zeros(4)
    return p, z, z.copy(), z.copy()


@dataclass
class Piecewise:
    """A poly4d trajectory being flown (``piecewise_traj``)."""

    coeffs: list[np.ndarray]
    """Per piece a (4, 8) array: x, y, z, yaw coefficients in seconds."""
    durations: list[float]
    t_begin: float
    timescale: float = 1.0
    reversed: bool = False
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    shift_yaw: float = 0.0

    @classmethod
    def from_memory(cls, mem: bytes, offset: int, n_pieces: int, t_begin: float,
                    timescale: float, reversed_: bool) -> Piecewise:
        coeffs, durations = [], []
        for i in range(max(n_pieces, 1)):
            start = offset + i * PIECE.size
            raw = bytes(mem[start:start + PIECE.size]).ljust(PIECE.size, b"\0")
            v = PIECE.unpack(raw)
            coeffs.append(np.array(v[:32], dtype=float).reshape(4, _DEG))
            durations.append(float(v[32]))
        return cls(coeffs, durations, t_begin, timescale, reversed_)

    @property
    def duration(self) -> float:
        return sum(self.durations) * self.timescale

    def finished(self, t: float) -> bool:
        return t - self.t_begin >= self.duration

    def _stretched(self, i: int) -> np.ndarray:
        s = self.timescale
        return self.coeffs[i] / np.array([s ** k for k in range(_DEG)])

    def eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration, jerk (each x, y, z, yaw) at onboard ``t`` (s)."""
        return self._eval_reversed(t) if self.reversed else self._eval_forward(t)

    def _transform(self, p: np.ndarray, v: np.ndarray, a: np.ndarray, j: np.ndarray):
        rot = _rot_z(normalize_radians(self.shift_yaw))
        out = []
        for vec in (p, v, a, j):
            w = vec.copy()
            w[:3] = rot @ vec[:3]
            out.append(w)
        out[0][3] += normalize_radians(self.shift_yaw)
        out[0][:3] += self.shift
        return tuple(out)

    def _eval_forward(self, t: float):
        t -= self.t_begin
        for i, dur in enumerate(self.durations):
            if t <= dur * self.timescale:
                return self._transform(*_derivs(self._stretched(i), t))
            t -= dur * self.timescale
        p = _derivs(self.coeffs[-1], self.durations[-1])[0]
        return _zero_higher(self._transform(p, *(np.zeros(4) for _ in range(3)))[0])

    def _eval_reversed(self, t: float):
        t -= self.t_begin
        for i in range(len(self.durations) - 1, -1, -1):
            dur = self.durations[i] * self.timescale
            if t <= dur:
                c = self._stretched(i).copy()
                c[:3, 0] += self.shift
                c[:, 1::2] *= -1.0  # polyreflect: p(−t)
                return tuple(_derivs(c, t - dur))
            t -= dur
        p = _derivs(self.coeffs[0], 0.0)[0].copy()
        p[:3] += self.shift
        return _zero_higher(p)


def _bezier_to_poly(points: list[float], duration: float) -> np.ndarray:
    """Monomial coefficients (t in seconds) of the Bézier curve over ``duration``."""
    n = len(points)
    c = np.zeros(_DEG)
    if n == 1 or duration <= 0.0:
        c[0] = points[0]
        return c
    d = n - 1
    for k in range(n):
        ck = sum(points[i] * math.comb(d, k) * math.comb(k, i) * (-1) ** (k - i)
                 for i in range(k + 1))
        c[k] = ck / duration ** k
    return c


@dataclass
class Compressed:
    """A compressed trajectory being flown (``piecewise_traj_compressed``)."""

    coeffs: list[np.ndarray]
    durations: list[float]
    t_begin: float
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @classmethod
    def from_memory(cls, mem: bytes, offset: int, t_begin: float) -> Compressed:
        def i16(at: int) -> int:
            return struct.unpack_from("<h", bytes(mem[at:at + 2]).ljust(2, b"\0"))[0]

        scales = (DISTANCE_SCALE,) * 3 + (ANGLE_SCALE,)
        prev = np.array([i16(offset + 2 * k) / scales[k] for k in range(4)])
        ptr = offset + 8
        coeffs: list[np.ndarray] = []
        durations: list[float] = []
        while ptr + 3 <= len(mem):
            header = mem[ptr]
            duration_ms = struct.unpack_from("<H", mem, ptr + 1)[0]
            if duration_ms == 0:
                break
            duration = duration_ms / 1000.0
            ptr += 3
            c = np.zeros((4, _DEG))
            for axis in range(4):
                n = _CONTROL_POINTS[(header >> (2 * axis)) & 0x3]
                pts = [float(prev[axis])] + [i16(ptr + 2 * q) / scales[axis] for q in range(n)]
                ptr += 2 * n
                c[axis] = _bezier_to_poly(pts, duration)
            coeffs.append(c)
            durations.append(duration)
            prev = _derivs(c, duration)[0]
        if not coeffs:  # no segment: hold the start point
            c = np.zeros((4, _DEG))
            c[:, 0] = prev
            coeffs, durations = [c], [0.0]
        return cls(coeffs, durations, t_begin)

    @property
    def duration(self) -> float:
        return sum(self.durations)

    def finished(self, t: float) -> bool:
        return t - self.t_begin >= self.duration

    def eval(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        t -= self.t_begin
        for c, dur in zip(self.coeffs, self.durations, strict=True):
            if t < dur:
                out = _derivs(c, max(t, 0.0))
                out[0] = out[0].copy()
                out[0][:3] += self.shift
                return tuple(out)
            t -= dur
        p = _derivs(self.coeffs[-1], self.durations[-1])[0].copy()
        p[:3] += self.shift
        return _zero_higher(p)
