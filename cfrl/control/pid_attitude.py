"""A port of the firmware's attitude and rate PID loops (``attitude_pid_controller.c``).

Two cascaded loops at 500 Hz (dt 0.002 s): the attitude PIDs turn roll, pitch, yaw errors
(deg, the legacy pitch sign: + nose up) into desired body rates (deg/s); the rate PIDs turn
rate errors into int16 roll, pitch, yaw commands, saturated to ±32767 and truncated toward
zero as a C ``(int16_t)`` conversion does.  The yaw attitude PID wraps its error into ±180°.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from cfrl.control.pid_core import PidObject
from cfrl.control.pid_params import ATTITUDE_RATE_HZ, PidParams

ATTITUDE_UPDATE_DT = 1.0 / ATTITUDE_RATE_HZ
"""s, fixed period of both loops."""

ROLL_RATE_INTEGRATION_LIMIT = 33.3
PITCH_RATE_INTEGRATION_LIMIT = 33.3
YAW_RATE_INTEGRATION_LIMIT = 166.7
"""deg (integrated deg/s), ``PID_*_RATE_INTEGRATION_LIMIT``."""
ROLL_INTEGRATION_LIMIT = 20.0
PITCH_INTEGRATION_LIMIT = 20.0
YAW_INTEGRATION_LIMIT = 360.0
"""deg·s, ``PID_*_INTEGRATION_LIMIT``."""

INT16_MAX = 32767


def saturate_int16(value: float) -> int:
    """``saturateSignedInt16``: clamp to ±32767 (not −32768, so it can be negated), truncate."""
    if value > INT16_MAX:
        return INT16_MAX
    if value < -INT16_MAX:
        return -INT16_MAX
    return math.trunc(value)


@dataclass
class AttitudeRates:
    """Desired body rates, deg/s (roll, pitch in the legacy sign, yaw)."""

    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


class AttitudePid:
    """The six PID objects of the attitude and rate loops, sharing gains with ``params``."""

    def __init__(self, params: PidParams) -> None:
        self.params = params
        dt = ATTITUDE_UPDATE_DT
        self.roll = PidObject(params.roll, dt)
        self.pitch = PidObject(params.pitch, dt)
        self.yaw = PidObject(params.yaw, dt)
        self.roll_rate = PidObject(params.roll_rate, dt)
        self.pitch_rate = PidObject(params.pitch_rate, dt)
        self.yaw_rate = PidObject(params.yaw_rate, dt)
        self.roll_output = 0
        self.pitch_output = 0
        self.yaw_output = 0
        self.init()

    def init(self) -> None:
        """``attitudeControllerInit``: memory cleared, limits and D filters as configured.

        The firmware runs it once at boot, so the filter enables and cut-offs in effect are
        those set before this call (a changed ``attFiltEn`` acts at the next power-on).
        """
        p = self.params
        rate_f = bool(p.rate_filt_enable)
        att_f = bool(p.att_filt_enable)
        hz = ATTITUDE_RATE_HZ
        dt = ATTITUDE_UPDATE_DT
        self.roll_rate.init(0.0, dt, hz, p.omx_filt_cutoff, rate_f)
        self.pitch_rate.init(0.0, dt, hz, p.omy_filt_cutoff, rate_f)
        self.yaw_rate.init(0.0, dt, hz, p.omz_filt_cutoff, rate_f)
        self.roll_rate.i_limit = ROLL_RATE_INTEGRATION_LIMIT
        self.pitch_rate.i_limit = PITCH_RATE_INTEGRATION_LIMIT
        self.yaw_rate.i_limit = YAW_RATE_INTEGRATION_LIMIT
        self.roll.init(0.0, dt, hz, p.att_filt_cutoff, att_f)
        self.pitch.init(0.0, dt, hz, p.att_filt_cutoff, att_f)
        self.yaw.init(0.0, dt, hz, p.att_filt_cutoff, att_f)
        self.roll.i_limit = ROLL_INTEGRATION_LIMIT
        self.pitch.i_limit = PITCH_INTEGRATION_LIMIT
        self.yaw.i_limit = YAW_INTEGRATION_LIMIT
        self.roll_output = self.pitch_output = self.yaw_output = 0

    def correct_attitude(self, roll: float, pitch: float, yaw: float, roll_des: float,
                         pitch_des: float, yaw_des: float) -> AttitudeRates:
        """``attitudeControllerCorrectAttitudePID``: angles (deg) → desired rates (deg/s)."""
        self.roll.desired = roll_des
        r = self.roll.update(roll)
        self.pitch.desired = pitch_des
        p = self.pitch.update(pitch)
        self.yaw.desired = yaw_des
        y = self.yaw.update(yaw, is_yaw_angle=True)
        return AttitudeRates(r, p, y)

    def correct_rate(self, roll_rate: float, pitch_rate: float, yaw_rate: float,
                     des: AttitudeRates) -> None:
        """``attitudeControllerCorrectRatePID``: rates (deg/s) → int16 commands."""
        self.roll_rate.desired = des.roll
        self.roll_output = saturate_int16(self.roll_rate.update(roll_rate))
        self.pitch_rate.desired = des.pitch
        self.pitch_output = saturate_int16(self.pitch_rate.update(pitch_rate))
        self.yaw_rate.desired = des.yaw
        self.yaw_output = saturate_int16(self.yaw_rate.update(yaw_rate))

    def reset_all(self, roll: float, pitch: float, yaw: float) -> None:
        """``attitudeControllerResetAllPID``: angle PIDs from the attitude, rate PIDs from 0."""
        self.roll.reset(roll)
        self.pitch.reset(pitch)
        self.yaw.reset(yaw)
        self.roll_rate.reset(0.0)
        self.pitch_rate.reset(0.0)
        self.yaw_rate.reset(0.0)

    def actuator_output(self) -> tuple[int, int, int]:
        """``attitudeControllerGetActuatorOutput``: (roll, pitch, yaw) int16 commands."""
        return self.roll_output, self.pitch_output, self.yaw_output
