"""From the firmware's ``setpoint_t`` to what cfrl's controllers take (:class:`Setpoint`).

The firmware's controllers read the per-axis modes themselves; cfrl's take one of four
:class:`~cfrl.control.setpoint.Mode` values plus flags, and the two controllers read them
differently, so the mapping depends on the controller in use:

- Mellinger (``controller_mellinger.c``): x absolute → POSITION; roll and pitch absolute with
  z disabled → MANUAL; anything else (velocity and hover setpoints, level-out, rate-mode
  manual setpoints) → HOLD_Z, its "hold z, level out" branch, which aims at the setpoint's z
  position as the firmware does.  Whenever z is disabled the thrust is the setpoint's
  (``thrust_given``), in every branch.  Yaw: absolute, by rate, from the quaternion (full
  state), or (none of them) 0°.
- PID: x/y absolute or velocity → POSITION with ``xy_velocity_mode`` (velocities in the body
  frame for hover setpoints), z velocity → ``z_velocity_mode``; z held with x/y released →
  HOLD_Z; everything released → MANUAL (rates with ``rp_rate_mode``).
- Lee (``controller_lee.c``) and Brescianini (``controller_brescianini.c``): the firmware
  modes as they are (``fw_modes``), with the jerk; they pick their branches themselves
  (:mod:`cfrl.control.lee`, :mod:`cfrl.control.brescianini`).

The all-zero setpoint (every mode disabled, no thrust: a stop, or no flight clearance) is
STOP for both: the motors stop and the controllers reset.  A setpoint that still names modes
but gives no thrust (a manual setpoint at thrust 0) is mapped as it is: the controllers see
its modes and rates as the firmware's do (the PID's mode-change reset, the yaw integration,
the Mellinger's previous rate setpoints), and output zero because the thrust is 0.
"""

from __future__ import annotations

import math
from dataclasses import fields

from cfrl.control.pid_position import SetpointModes
from cfrl.control.pid_position import StabMode as PidStabMode
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.firmware.commander import FwSetpoint, StabMode

_FIELDS = {f.name for f in fields(Setpoint)}
# the PID's body-frame and rate-mode flags arrived with cfrl.control.pid; an older Setpoint
# lacks them, and then body velocities are turned into world velocities here
_HAS_BODY = "velocity_body" in _FIELDS
_HAS_RP_RATE = "rp_rate_mode" in _FIELDS
_HAS_FW_MODES = "fw_modes" in _FIELDS

STOP = Setpoint(mode=Mode.STOP)


def _common(sp: FwSetpoint) -> dict:
    return {
        "pos": tuple(sp.pos), "vel": tuple(sp.vel), "acc": tuple(sp.acc),
        "yaw_deg": sp.yaw, "yaw_rate_deg": sp.yaw_rate, "roll_deg": sp.roll,
        "pitch_deg": sp.pitch, "roll_rate_deg": sp.roll_rate, "pitch_rate_deg": sp.pitch_rate,
        "thrust": sp.thrust, "yaw_rate_mode": sp.mode_yaw == StabMode.VELOCITY,
    }


def _is_zero(sp: FwSetpoint) -> bool:
    return sp.thrust <= 0.0 and not any((sp.mode_x, sp.mode_y, sp.mode_z, sp.mode_roll,
                                         sp.mode_pitch, sp.mode_yaw, sp.mode_quat))


def for_mellinger(sp: FwSetpoint) -> Setpoint:
    """The setpoint as the firmware's Mellinger reads it."""
    if _is_zero(sp):
        return STOP
    kw = _common(sp)
    kw["thrust_given"] = sp.mode_z == StabMode.DISABLE
    if sp.mode_yaw not in (StabMode.ABS, StabMode.VELOCITY) and sp.mode_quat != StabMode.ABS:
        kw["yaw_deg"] = 0.0  # desiredYaw keeps its initial 0
    # (a quaternion setpoint, full state, carries its yaw in sp.yaw already)
    if sp.mode_x == StabMode.ABS:
        return Setpoint(mode=Mode.POSITION, **kw)
    if sp.mode_roll == StabMode.ABS and sp.mode_pitch == StabMode.ABS and \
            sp.mode_z == StabMode.DISABLE:
        return Setpoint(mode=Mode.MANUAL, **kw)
    return Setpoint(mode=Mode.HOLD_Z, **kw)


def _fw_modes(sp: FwSetpoint) -> SetpointModes:
    m = PidStabMode
    return SetpointModes(x=m(sp.mode_x), y=m(sp.mode_y), z=m(sp.mode_z), roll=m(sp.mode_roll),
                         pitch=m(sp.mode_pitch), yaw=m(sp.mode_yaw), quat=m(sp.mode_quat))


def for_lee(sp: FwSetpoint, yaw_deg: float = 0.0) -> Setpoint:
    """The setpoint as the firmware's Lee reads it: every field and mode, the jerk included
    (``yaw_deg`` unused: the Lee takes the estimate's yaw from the state)."""
    if _is_zero(sp):
        return STOP
    return Setpoint(mode=Mode.POSITION, fw_modes=_fw_modes(sp), jerk=tuple(sp.jerk),
                    **_common(sp))


def for_pid(sp: FwSetpoint, yaw_deg: float) -> Setpoint:
    """The setpoint as the firmware's PID reads it; ``yaw_deg`` is the estimated yaw (used to
    turn body velocities into world ones when :class:`Setpoint` has no body flag)."""
    if _is_zero(sp):
        return STOP
    kw = _common(sp)
    if _HAS_FW_MODES:
        kw["fw_modes"] = _fw_modes(sp)
    rate = sp.mode_roll == StabMode.VELOCITY or sp.mode_pitch == StabMode.VELOCITY
    if _HAS_RP_RATE:
        kw["rp_rate_mode"] = rate
    xy_on = sp.mode_x != StabMode.DISABLE and sp.mode_y != StabMode.DISABLE
    if not xy_on and sp.mode_z == StabMode.DISABLE:
        return Setpoint(mode=Mode.MANUAL, **kw)
    kw["z_velocity_mode"] = sp.mode_z == StabMode.VELOCITY
    if not xy_on:
        return Setpoint(mode=Mode.HOLD_Z, **kw)
    kw["xy_velocity_mode"] = sp.mode_x == StabMode.VELOCITY
    if sp.velocity_body:
        if _HAS_BODY:
            kw["velocity_body"] = True
        else:
            c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
            vx, vy, vz = sp.vel
            kw["vel"] = (vx * c - vy * s, vx * s + vy * c, vz)
    return Setpoint(mode=Mode.POSITION, **kw)


def _mellinger_map(sp: FwSetpoint, yaw_deg: float) -> Setpoint:
    return for_mellinger(sp)


CONTROLLER_SETPOINTS = {"pid": for_pid, "mellinger": _mellinger_map, "brescianini": for_lee,
                        "lee": for_lee, "oot": _mellinger_map}
"""Each simulated controller's mapping, ``(setpoint, estimated yaw deg) → Setpoint``, by its
:data:`cfrl.control.stabilizer.CONTROLLERS` name (``oot``: the app reads the firmware's
``setpoint_t`` itself, :mod:`cfrl.firmware.oot`; the twin keeps the Mellinger's form beside it)."""


def level_out(sp: FwSetpoint) -> FwSetpoint:
    """The supervisor's warning override: release x/y, roll and pitch 0, yaw rate 0, keep z."""
    out = sp.copy()
    out.mode_x = out.mode_y = StabMode.DISABLE
    out.mode_roll = out.mode_pitch = StabMode.ABS
    out.mode_yaw = StabMode.VELOCITY
    out.roll = out.pitch = out.yaw_rate = 0.0
    return out
