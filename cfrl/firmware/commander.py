"""Streamed setpoints (CRTP ports 3 and 7) and the commander's priority rule.

The generic commander (port 7, channel 0) decodes stop (0), legacy velocity world (1), legacy
z-distance (2), legacy hover (5), position (7), velocity world (8), z-distance (9), hover (10)
and manual (11) as ``crtp_commander_generic.c`` does; channel 1 type 0 is
notify_setpoint_stop.  A packet whose size does not match its type (the firmware asserts)
is ignored; an unknown type becomes the all-zero setpoint, as in the firmware, which stops the
motors.  The legacy commander (port 3, ``<fffH`` roll, pitch, yaw rate, thrust) follows
``crtp_commander_rpyt.c``: thrust stays locked until a zero-thrust packet, the ``flightmode``
parameters select angle or rate per axis, altitude hold, position hold and position set, and
``yawMode`` what is front: X mode (2, the default ``DEFAULT_YAW_MODE``, and any unknown value)
leaves roll and pitch as sent, plus mode (1) rotates them by 45°, carefree (0) fails the
firmware's ``ASSERT(false)`` in ``yawModeUpdate`` (:class:`~cfrl.firmware.cfassert.FirmwareAssert`)
on every packet that takes the yaw-rate path (yaw in rate mode, ``posSet`` off), whatever its
thrust.

Priorities (``commander.c``): the high-level commander writes at 1, streamed setpoints at 2;
a lower priority cannot overwrite a higher one until notify_setpoint_stop relaxes it, and a
streamed setpoint stops the high-level planner.  Units here are the firmware's: m, m/s,
degrees, deg/s, PWM counts.

Non-finite values: neither C decoder checks its floats, and a NaN or ±inf roll, pitch, yaw rate,
position or velocity would sit in the commander's slot (at the streaming priority, above the
high-level commander) while the controller fails on it every millisecond.  The simulation
refuses such a packet at decode instead (:class:`NonFiniteSetpoint`, before the legacy thrust
lock is touched): the firmware drops it and counts it, and the setpoint in force stays.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np

from cfrl.firmware.cfassert import RPYT_CAREFREE_LINE, RPYT_FILE, FirmwareAssert
from cfrl.geometry import RAD2DEG, yaw_from_quat

PRIORITY_DISABLE = 0
PRIORITY_HIGHLEVEL = 1
PRIORITY_CRTP = 2

LEGACY_MIN_THRUST = 1000
LEGACY_MAX_THRUST = 60000


class StabMode(IntEnum):
    """``stab_mode_t``: how one axis of a setpoint is controlled."""

    DISABLE = 0
    ABS = 1
    VELOCITY = 2


def _vec() -> list[float]:
    return [0.0, 0.0, 0.0]


@dataclass
class FwSetpoint:
    """The firmware's ``setpoint_t`` (the parts cfrl's controllers use).

    Positions m, velocities m/s, accelerations m/s² (world frame unless ``velocity_body``),
    attitude deg (pitch in the legacy sign as the commander stores it), rates deg/s, thrust
    PWM counts.  ``timestamp_ms`` is when the commander accepted it (onboard ms).
    """

    pos: list[float] = field(default_factory=_vec)
    vel: list[float] = field(default_factory=_vec)
    acc: list[float] = field(default_factory=_vec)
    jerk: list[float] = field(default_factory=_vec)
    """m/s³: the high-level commander's (``crtp_commander_high_level.c``); 0 otherwise."""
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    roll_rate: float = 0.0
    pitch_rate: float = 0.0
    yaw_rate: float = 0.0
    thrust: float = 0.0
    mode_x: StabMode = StabMode.DISABLE
    mode_y: StabMode = StabMode.DISABLE
    mode_z: StabMode = StabMode.DISABLE
    mode_roll: StabMode = StabMode.DISABLE
    mode_pitch: StabMode = StabMode.DISABLE
    mode_yaw: StabMode = StabMode.DISABLE
    mode_quat: StabMode = StabMode.DISABLE
    velocity_body: bool = False
    timestamp_ms: int = 0

    def copy(self) -> FwSetpoint:
        return replace(self, pos=list(self.pos), vel=list(self.vel), acc=list(self.acc),
                       jerk=list(self.jerk))


class NonFiniteSetpoint(ValueError):
    """A setpoint packet carrying NaN or ±inf: dropped by the firmware (see the module)."""


def _check_finite(sp: FwSetpoint, what: str) -> FwSetpoint:
    values = (*sp.pos, *sp.vel, *sp.acc, sp.roll, sp.pitch, sp.yaw, sp.roll_rate,
              sp.pitch_rate, sp.yaw_rate, sp.thrust)
    if not all(math.isfinite(v) for v in values):
        raise NonFiniteSetpoint(f"{what} setpoint with a non-finite value")
    return sp


_F4 = struct.Struct("<ffff")
_MANUAL = struct.Struct("<fffHB")


def _position(d: bytes) -> FwSetpoint:
    x, y, z, yaw = _F4.unpack(d)
    return FwSetpoint(pos=[x, y, z], yaw=yaw, mode_x=StabMode.ABS, mode_y=StabMode.ABS,
                      mode_z=StabMode.ABS, mode_yaw=StabMode.ABS)


def _velocity(d: bytes, yaw_sign: float) -> FwSetpoint:
    vx, vy, vz, yawrate = _F4.unpack(d)
    v = StabMode.VELOCITY
    return FwSetpoint(vel=[vx, vy, vz], yaw_rate=yaw_sign * yawrate, mode_x=v, mode_y=v,
                      mode_z=v, mode_yaw=v)


def _zdistance(d: bytes, yaw_sign: float) -> FwSetpoint:
    roll, pitch, yawrate, z = _F4.unpack(d)
    return FwSetpoint(pos=[0.0, 0.0, z], roll=roll, pitch=pitch, yaw_rate=yaw_sign * yawrate,
                      mode_z=StabMode.ABS, mode_yaw=StabMode.VELOCITY, mode_roll=StabMode.ABS,
                      mode_pitch=StabMode.ABS)


def _hover(d: bytes, yaw_sign: float) -> FwSetpoint:
    vx, vy, yawrate, z = _F4.unpack(d)
    v = StabMode.VELOCITY
    return FwSetpoint(pos=[0.0, 0.0, z], vel=[vx, vy, 0.0], yaw_rate=yaw_sign * yawrate,
                      mode_x=v, mode_y=v, mode_z=StabMode.ABS, mode_yaw=v, velocity_body=True)


def _manual(d: bytes) -> FwSetpoint:
    roll, pitch, yawrate, thrust, rate = _MANUAL.unpack(d)
    rp = StabMode.VELOCITY if rate else StabMode.ABS
    sp = FwSetpoint(yaw_rate=yawrate, thrust=float(thrust), mode_roll=rp, mode_pitch=rp,
                    mode_yaw=StabMode.VELOCITY)
    if rate:
        sp.roll_rate, sp.pitch_rate = roll, pitch
    else:
        sp.roll, sp.pitch = roll, pitch
    return sp


_FULL_STATE = struct.Struct("<hhhhhhhhhIhhh")
_MILLIRAD_TO_DEG = 180.0 / (math.pi * 1000.0)


def quat_decompress(comp: int) -> tuple[float, float, float, float]:
    """``quatdecompress`` of ``quatcompress.h``: x, y, z, w from the 32-bit smallest-three
    encoding (2 bits index of the largest, then 10 bits sign+magnitude for each other one)."""
    mask = (1 << 9) - 1
    largest = comp >> 30
    q = [0.0, 0.0, 0.0, 0.0]
    sum_sq = 0.0
    for i in range(3, -1, -1):
        if i != largest:
            mag = comp & mask
            neg = (comp >> 9) & 1
            comp >>= 10
            q[i] = -math.sqrt(0.5) * mag / mask if neg else math.sqrt(0.5) * mag / mask
            sum_sq += q[i] * q[i]
    q[largest] = math.sqrt(max(0.0, 1.0 - sum_sq))
    return q[0], q[1], q[2], q[3]


def _full_state(d: bytes) -> FwSetpoint:
    """``fullStateDecoder``: mm, mm/s, mm/s² as int16, a compressed attitude quaternion and
    body rates in milliradians/s (the firmware reads them so, whatever the sender meant)."""
    x, y, z, vx, vy, vz, ax, ay, az, quat, rr, pr, yr = _FULL_STATE.unpack(d)
    qx, qy, qz, qw = quat_decompress(quat)
    yaw = yaw_from_quat(qx, qy, qz, qw) * RAD2DEG
    a = StabMode.ABS
    return FwSetpoint(pos=[x / 1000.0, y / 1000.0, z / 1000.0],
                      vel=[vx / 1000.0, vy / 1000.0, vz / 1000.0],
                      acc=[ax / 1000.0, ay / 1000.0, az / 1000.0],
                      roll_rate=rr * _MILLIRAD_TO_DEG, pitch_rate=pr * _MILLIRAD_TO_DEG,
                      yaw_rate=yr * _MILLIRAD_TO_DEG, yaw=yaw,
                      mode_x=a, mode_y=a, mode_z=a, mode_quat=a)


# type → (payload size, decoder)
_GENERIC = {
    0: (None, lambda d: FwSetpoint()),
    1: (16, lambda d: _velocity(d, -1.0)),
    2: (16, lambda d: _zdistance(d, -1.0)),
    5: (16, lambda d: _hover(d, -1.0)),
    6: (_FULL_STATE.size, _full_state),
    7: (16, _position),
    8: (16, lambda d: _velocity(d, 1.0)),
    9: (16, lambda d: _zdistance(d, 1.0)),
    10: (16, lambda d: _hover(d, 1.0)),
    11: (_MANUAL.size, _manual),
}


def decode_generic(data: bytes) -> FwSetpoint | None:
    """The setpoint in a port-7 channel-0 payload; None for a malformed one (ignored).

    Types the simulation does not decode (CPPM emulation, alt-hold) and unknown
    types give the all-zero setpoint, as the firmware's zeroed setpoint without a decoder.
    Raises :class:`NonFiniteSetpoint` for a payload with a NaN or infinite float.
    """
    if not data:
        return None
    kind = data[0]
    size, decoder = _GENERIC.get(kind, (None, None))
    if decoder is None:
        return FwSetpoint()
    body = data[1:]
    if size is not None and len(body) != size:
        return None
    return _check_finite(decoder(body), f"generic type {kind}")


@dataclass
class LegacyModes:
    """The ``flightmode`` parameters the legacy commander reads."""

    althold: bool = False
    poshold: bool = False
    pos_set: bool = False
    yaw_mode: int = 2
    """``YawModeType``: 0 carefree (asserts in 2026.08), 1 plus mode, 2 X mode."""
    roll_angle: bool = True
    pitch_angle: bool = True
    yaw_angle: bool = False


class LegacyDecoder:
    """``crtp_commander_rpyt.c``: roll, pitch (legacy sign), yaw rate, thrust."""

    def __init__(self) -> None:
        self.thrust_locked = True
        self.modes = LegacyModes()

    def decode(self, data: bytes, active_priority: int) -> FwSetpoint | None:
        """Decode one ``<fffH`` packet (None for a wrong size).

        Raises :class:`NonFiniteSetpoint` for a NaN or infinite roll, pitch or yaw rate, before
        anything (the thrust lock) changes.  Raises
        :class:`~cfrl.firmware.cfassert.FirmwareAssert` in carefree mode, as
        ``yawModeUpdate``'s ``ASSERT(false)``: after the thrust lock is updated, before the
        setpoint reaches the commander."""
        if len(data) != 14:
            return None
        roll, pitch, yaw, thrust = struct.unpack("<fffH", data)
        if not (math.isfinite(roll) and math.isfinite(pitch) and math.isfinite(yaw)):
            raise NonFiniteSetpoint("legacy setpoint with a non-finite roll, pitch or yaw rate")
        m = self.modes
        if active_priority == PRIORITY_DISABLE:
            self.thrust_locked = True
        if thrust == 0:
            self.thrust_locked = False
        sp = FwSetpoint()
        sp.thrust = 0.0 if self.thrust_locked or thrust < LEGACY_MIN_THRUST else float(
            min(thrust, LEGACY_MAX_THRUST))
        if m.althold:
            sp.thrust = 0.0
            sp.mode_z = StabMode.VELOCITY
            sp.vel[2] = (thrust - 32767.0) / 32767.0
        if m.poshold:
            sp.mode_x = sp.mode_y = StabMode.VELOCITY
            sp.vel[0], sp.vel[1] = pitch / 30.0, roll / 30.0
        elif m.pos_set and thrust != 0:
            sp.mode_x = sp.mode_y = sp.mode_z = sp.mode_yaw = StabMode.ABS
            sp.pos = [-pitch, roll, thrust / 1000.0]
            sp.yaw = yaw
            sp.thrust = 0.0
        else:
            if m.roll_angle:
                sp.mode_roll, sp.roll = StabMode.ABS, roll
            else:
                sp.mode_roll, sp.roll_rate = StabMode.VELOCITY, roll
            if m.pitch_angle:
                sp.mode_pitch, sp.pitch = StabMode.ABS, pitch
            else:
                sp.mode_pitch, sp.pitch_rate = StabMode.VELOCITY, pitch
        if not m.pos_set:  # posSet skips the yaw block whatever the thrust (unlike roll/pitch)
            if m.yaw_angle:
                sp.mode_yaw, sp.yaw = StabMode.ABS, yaw
            else:
                sp.yaw_rate = -yaw  # legacy rate input is inverted
                if m.yaw_mode == 0:
                    raise FirmwareAssert(RPYT_FILE, RPYT_CAREFREE_LINE)
                if m.yaw_mode == 1:
                    _rotate_plus(sp)
                sp.mode_yaw = StabMode.VELOCITY
        return sp


_F32 = np.float32
_PLUS_RAD = _F32(45 * math.pi / 180)
_PLUS_COS, _PLUS_SIN = _F32(math.cos(_PLUS_RAD)), _F32(math.sin(_PLUS_RAD))


def _rotate_plus(sp: FwSetpoint) -> None:
    """``rotateYaw(setpoint, 45°)``: the attitude (not the rates) in float32, as the C does
    (``cosf``/``sinf`` of the float angle; each product and difference rounded to float)."""
    r, p = _F32(sp.roll), _F32(sp.pitch)
    sp.roll = float(_F32(_F32(r * _PLUS_COS) - _F32(p * _PLUS_SIN)))
    sp.pitch = float(_F32(_F32(p * _PLUS_COS) + _F32(r * _PLUS_SIN)))


class Commander:
    """The setpoint slot with its priority (``commander.c``)."""

    def __init__(self) -> None:
        self.priority = PRIORITY_DISABLE
        self.setpoint = FwSetpoint()

    def set(self, sp: FwSetpoint, priority: int, now_ms: int) -> bool:
        """Accept ``sp`` unless a higher priority holds the slot; True when accepted."""
        if priority < self.priority:
            return False
        sp.timestamp_ms = now_ms
        self.setpoint = sp
        self.priority = priority
        return True

    def relax(self) -> None:
        """notify_setpoint_stop: hand the slot back to the high-level commander."""
        self.priority = PRIORITY_HIGHLEVEL

    def age_ms(self, now_ms: int) -> int:
        """Time since the current setpoint was accepted, ms."""
        return now_ms - self.setpoint.timestamp_ms
