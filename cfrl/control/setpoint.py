"""Setpoints as the firmware's controllers receive them (``setpoint_t``, reduced).

Positions m, velocities m/s, accelerations m/s², angles and rates in degrees and deg/s
(the firmware's setpoint units), thrust in PWM counts.  Fields hold floats for one drone or
arrays of shape (N, 3) / (N,) for a batch.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any


class Mode(IntEnum):
    """Which of the firmware's setpoint mode combinations is active."""

    POSITION = 0
    """x, y, z absolute: full position control (position, velocity, acceleration feed-forward)."""
    MANUAL = 1
    """roll, pitch absolute and z disabled: attitude and thrust given directly."""
    HOLD_Z = 2
    """Any other combination: the Mellinger holds z and levels out (its safe branch)."""
    STOP = 3
    """Motors off."""


@dataclass
class Setpoint:
    """One control target.  ``yaw_rate_mode`` selects yaw by rate instead of absolute angle."""

    pos: Any = (0.0, 0.0, 0.0)
    vel: Any = (0.0, 0.0, 0.0)
    acc: Any = (0.0, 0.0, 0.0)
    jerk: Any = (0.0, 0.0, 0.0)
    """m/s³, the high-level commander's (``setpoint_t.jerk``); the Lee reads it."""
    yaw_deg: Any = 0.0
    yaw_rate_deg: Any = 0.0
    roll_deg: Any = 0.0
    pitch_deg: Any = 0.0
    roll_rate_deg: Any = 0.0
    pitch_rate_deg: Any = 0.0
    thrust: Any = 0.0
    mode: Mode = Mode.POSITION
    yaw_rate_mode: bool = False
    xy_velocity_mode: bool = False
    """x, y given as velocities (velocity_world / hover setpoints); the PID honours it."""
    z_velocity_mode: bool = False
    """z given as a velocity (velocity_world); the PID honours it."""
    velocity_body: bool = False
    """vx, vy are in the body-yaw frame, not the world (hover setpoints); the PID honours it."""
    rp_rate_mode: bool = False
    """Roll and pitch given as rates (roll_rate_deg, pitch_rate_deg), the legacy commander's
    rate mode (``modeVelocity``); the PID honours it."""
    thrust_given: bool = False
    """z disabled (``mode.z == modeDisable``): the thrust is ``thrust`` as given, whatever the
    branch (``controller_mellinger.c`` output stage); the Mellinger honours it."""
    fw_modes: Any = None
    """The firmware ``setpoint_mode_t`` this setpoint came from (a
    :class:`~cfrl.control.pid_position.SetpointModes`), when it came from the commander: the
    PID compares these, as the firmware's memcmp does, to reset on a mode change."""
