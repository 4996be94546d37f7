"""A port of the firmware's default cascaded PID controller (``controller_pid.c``).

Called on every 1 kHz stabilizer tick, it gates its loops on the tick as the firmware's
``RATE_DO_EXECUTE`` does: position and velocity PIDs (:mod:`cfrl.control.pid_position`) when
the tick is a multiple of 10 (100 Hz), attitude and rate PIDs (:mod:`cfrl.control.pid_attitude`)
when it is a multiple of 2 (500 Hz).  Between runs it holds its last roll/pitch/yaw commands,
as the stabilizer's ``control_t`` does.  Other firmware conventions kept:

- a change of the setpoint's mode combination re-initialises every PID (no control bump);
  the first call always does, the previous modes being all-disabled at power-on;
- yaw in rate mode integrates the yaw rate into the yaw setpoint (kept within ±yawMaxDelta of
  the estimate when that is non-zero); absolute yaw is taken as given; both wrapped to ±180°;
- z disabled (manual): the setpoint's thrust is used; x or y disabled: the setpoint's roll and
  pitch are the attitude targets; roll/pitch in rate mode override the attitude loop's rates;
- attitude angles come from the quaternion as the Kalman estimator computes them, with the
  legacy pitch sign (+ nose up); the rate loop gets gyro x, −gyro y, gyro z;
- ``control->yaw = −yaw``; a zero thrust zeroes all commands, re-initialises the PIDs and
  takes the estimated yaw as the yaw setpoint.

Scalar only (one drone on Python floats), double precision where the firmware uses float32,
except the yaw target (``attitudeDesired.yaw``): it integrates the yaw rate over whole
segments, so its float32 rounding accumulates instead of staying at one rounding, and it is
kept in float32 step by step as the firmware computes it (the rate times the float32 dt, the
sum, the yawMaxDelta clamp each rounded).
The quaternion-attitude setpoint mode (``mode.quat``) has no :class:`Setpoint` field and is
never active here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from cfrl.control.mellinger import ControlOutput
from cfrl.control.pid_attitude import ATTITUDE_UPDATE_DT, AttitudePid, AttitudeRates
from cfrl.control.pid_core import f32
from cfrl.control.pid_params import (
    ATTITUDE_RATE_HZ,
    PARAM_TABLE,
    POSITION_RATE_HZ,
    PidParams,
    get_param,
    set_param,
)
from cfrl.control.pid_position import PositionPid, PositionTarget, SetpointModes, StabMode
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.geometry import legacy_rpy_deg

MAIN_LOOP_HZ = 1000

_ATTITUDE_UPDATE_DT_F32 = f32(ATTITUDE_UPDATE_DT)
"""``ATTITUDE_UPDATE_DT``, ``(float)(1.0f/ATTITUDE_RATE)``: 0.002 as a float32, s."""

_STOP = Setpoint(mode=Mode.STOP)
"""The firmware's stopped setpoint is all zeros: every mode disabled, thrust 0."""


def rate_do_execute(rate_hz: int, tick: int) -> bool:
    """``RATE_DO_EXECUTE``: whether a loop at ``rate_hz`` runs on 1 kHz stabilizer ``tick``."""
    return tick % (MAIN_LOOP_HZ // rate_hz) == 0


def cap_angle(angle_deg: float) -> float:
    """``capAngle``: wrap an angle into [−180, 180] degrees, in O(1).

    The firmware subtracts (adds) 360 while the angle is above 180 (below −180), so a value
    above 180 ends in (−180, 180] and one below −180 in [−180, 180); ``fmod`` gives the same
    result in one step and exactly (the loop's repeated subtraction rounds).  A received yaw
    can be any float: the loop takes |angle|/360 steps and never ends for ±inf, or once
    360 is below half the value's float spacing (|angle| ≥ 2**33 in the STM32's float32, when
    the hung stabilizer lets the STM32's watchdog reset it).  Here NaN passes through as in
    the C (no comparison holds) and ±inf gives NaN: the stabilizer turns a non-finite output
    into stopped motors and a restarted controller on the same tick.
    """
    if -180.0 <= angle_deg <= 180.0 or math.isnan(angle_deg):
        return angle_deg
    if math.isinf(angle_deg):
        return math.nan
    wrapped = math.fmod(angle_deg, 360.0)  # exact, with the sign of angle_deg
    if wrapped > 180.0:
        wrapped -= 360.0
    elif wrapped < -180.0:
        wrapped += 360.0
    return wrapped


legacy_attitude_deg = legacy_rpy_deg
"""Roll, pitch (legacy sign), yaw in degrees from a quaternion, as ``state->attitude``."""


def setpoint_modes(sp: Setpoint) -> SetpointModes:
    """The firmware's ``setpoint_mode_t`` for a :class:`Setpoint`.

    POSITION: x, y, z absolute (or velocity per ``xy_velocity_mode`` / ``z_velocity_mode``);
    MANUAL: roll, pitch absolute (rates with ``rp_rate_mode``), x, y, z disabled;
    HOLD_Z: z absolute, x, y disabled, roll and pitch from the setpoint (0 levels out), as the
    commander's watchdog leaves it; STOP: everything disabled.  Yaw is absolute, or a rate
    with ``yaw_rate_mode``.
    """
    if sp.mode == Mode.STOP:
        return SetpointModes()
    if sp.fw_modes is not None:
        return sp.fw_modes
    yaw = StabMode.VELOCITY if sp.yaw_rate_mode else StabMode.ABS
    rp = StabMode.VELOCITY if sp.rp_rate_mode else StabMode.ABS
    if sp.mode == Mode.MANUAL:
        return SetpointModes(roll=rp, pitch=rp, yaw=yaw)
    z = StabMode.VELOCITY if sp.z_velocity_mode else StabMode.ABS
    if sp.mode == Mode.HOLD_Z:
        return SetpointModes(z=z, roll=rp, pitch=rp, yaw=yaw)
    xy = StabMode.VELOCITY if sp.xy_velocity_mode else StabMode.ABS
    return SetpointModes(x=xy, y=xy, z=z, yaw=yaw)


class PidController:
    """The firmware's cascaded PID controller for one drone (``stabilizer.controller`` = 1).

    ``config`` holds every tunable (:class:`~cfrl.control.pid_params.PidParams`, firmware
    defaults); :meth:`params` / :meth:`set_param` read and write it by firmware name.
    """

    def __init__(self, params: PidParams | None = None) -> None:
        self.config = params if params is not None else PidParams()
        self.attitude = AttitudePid(self.config)
        self.position = PositionPid(self.config)
        self.reset()

    def reset(self) -> None:
        """Memory back to power-on (PIDs, D filters, targets, held commands); parameters kept.

        Like a reboot with the parameters stored: filter enables and cut-offs set since the
        last reset take effect here, as the firmware reads them at boot only.
        """
        self.attitude.init()
        self.position.init()
        self.roll_desired = 0.0
        self.pitch_desired = 0.0
        self.yaw_desired = 0.0
        """Attitude targets, deg (``attitudeDesired``; pitch in the legacy sign)."""
        self.rate_desired = AttitudeRates()
        self.actuator_thrust = 0.0
        """PWM counts, before power distribution (``actuatorThrust``)."""
        self._previous_modes = SetpointModes()
        # the stabilizer's control_t persists between ticks; the PID writes parts of it
        self._thrust = 0.0
        self._roll = 0
        self._pitch = 0
        self._yaw = 0
        self._cmd = (0.0, 0.0, 0.0, 0.0)
        self._gyro_rad = (0.0, 0.0, 0.0)

    def _reinitialize(self, pos: Sequence[float], roll: float, pitch: float, yaw: float) -> None:
        # controllerPidReinitialize: the PIDs restart from the current state
        self.position.reset_all_pid(pos[0], pos[1], pos[2])
        self.position.reset_all_filters()
        self.attitude.reset_all(roll, pitch, yaw)
        self.roll_desired = roll
        self.pitch_desired = pitch

    def update(self, sp: Setpoint, pos: Sequence[float], vel: Sequence[float],
               quat: Sequence[float], gyro_dps: Sequence[float], tick: int) -> ControlOutput:
        """One 1 kHz stabilizer tick.

        Args:
            sp: setpoint (positions m, velocities m/s, angles deg, rates deg/s, thrust PWM).
            pos: estimated position, m (world); vel: estimated velocity, m/s (world).
            quat: attitude quaternion x, y, z, w (body to world).
            gyro_dps: filtered body rates, deg/s (x forward, y left, z up).
            tick: the stabilizer's tick counter (1 kHz), which gates the loops.

        Returns:
            thrust in PWM counts, roll/pitch/yaw int16 commands (legacy: + pitch nose up).
        """
        if sp.mode == Mode.STOP:
            sp = _STOP
        modes = setpoint_modes(sp)
        p = (float(pos[0]), float(pos[1]), float(pos[2]))
        v = (float(vel[0]), float(vel[1]), float(vel[2]))
        roll, pitch, yaw = legacy_attitude_deg(quat)

        if modes != self._previous_modes:
            self._reinitialize(p, roll, pitch, yaw)
        self._previous_modes = modes

        # the yaw target is an integrator kept in float32, each step rounded as the
        # firmware's float arithmetic rounds it: in double, a steady yaw rate drifts from the
        # firmware's target by up to half a float32 spacing a step (7.6e-6° near ±180°),
        # 2e-3° after 300 steps, which the yaw gains (6 × 120) turn into 2 int16 units
        yaw32 = f32(yaw)  # state->attitude.yaw is a float
        attitude_tick = rate_do_execute(ATTITUDE_RATE_HZ, tick)
        if attitude_tick:
            if modes.yaw == StabMode.VELOCITY:
                step = f32(f32(float(sp.yaw_rate_deg)) * _ATTITUDE_UPDATE_DT_F32)
                self.yaw_desired = cap_angle(f32(self.yaw_desired + step))
                max_delta = f32(self.config.yaw_max_delta)
                if max_delta != 0.0:
                    delta = cap_angle(f32(self.yaw_desired - yaw32))
                    if delta > max_delta:
                        self.yaw_desired = f32(yaw32 + max_delta)
                    elif delta < -max_delta:
                        self.yaw_desired = f32(yaw32 - max_delta)
            elif modes.yaw == StabMode.ABS or modes.quat == StabMode.ABS:
                # a quaternion setpoint (full state) carries its yaw in yaw_deg
                self.yaw_desired = f32(float(sp.yaw_deg))
            self.yaw_desired = cap_angle(self.yaw_desired)

        if rate_do_execute(POSITION_RATE_HZ, tick):
            target = PositionTarget(
                modes=modes, x=float(sp.pos[0]), y=float(sp.pos[1]), z=float(sp.pos[2]),
                vx=float(sp.vel[0]), vy=float(sp.vel[1]), vz=float(sp.vel[2]),
                velocity_body=bool(sp.velocity_body))
            self.actuator_thrust, self.roll_desired, self.pitch_desired = \
                self.position.position(target, p, v, yaw)

        if attitude_tick:
            if modes.z == StabMode.DISABLE:
                self.actuator_thrust = float(sp.thrust)
            if modes.x == StabMode.DISABLE or modes.y == StabMode.DISABLE:
                self.roll_desired = float(sp.roll_deg)
                self.pitch_desired = float(sp.pitch_deg)
            rates = self.attitude.correct_attitude(roll, pitch, yaw, self.roll_desired,
                                                   self.pitch_desired, self.yaw_desired)
            if modes.roll == StabMode.VELOCITY:
                rates.roll = float(sp.roll_rate_deg)
            if modes.pitch == StabMode.VELOCITY:
                rates.pitch = float(sp.pitch_rate_deg)
            self.rate_desired = rates
            gx, gy, gz = (float(gyro_dps[i]) for i in range(3))
            self.attitude.correct_rate(gx, -gy, gz, rates)
            r, pt, y = self.attitude.actuator_output()
            self._roll, self._pitch, self._yaw = r, pt, -y
            # the firmware logs cmd_thrust before this tick's thrust is written: the last one
            self._cmd = (self._thrust, float(self._roll), float(self._pitch), float(self._yaw))
            self._gyro_rad = (math.radians(gx), -math.radians(gy), math.radians(gz))

        self._thrust = self.actuator_thrust
        if self._thrust == 0.0:
            self._thrust = 0.0
            self._roll = self._pitch = self._yaw = 0
            self._cmd = (0.0, 0.0, 0.0, 0.0)
            self._reinitialize(p, roll, pitch, yaw)
            self.yaw_desired = yaw32
        return ControlOutput(thrust=self._thrust, roll=float(self._roll), pitch=float(self._pitch),
                             yaw=float(self._yaw))

    def log_values(self) -> dict[str, float]:
        """The firmware's ``controller`` log group (``accelz`` aside: no accelerometer here).

        cmd_* are the commands (cmd_thrust one tick behind, as logged), r_* gyro rad/s (pitch
        legacy sign), actuatorThrust PWM, roll/pitch/yaw the attitude targets deg, *Rate the
        desired rates deg/s.
        """
        ct, cr, cp, cy = self._cmd
        return {
            "controller.cmd_thrust": ct, "controller.cmd_roll": cr,
            "controller.cmd_pitch": cp, "controller.cmd_yaw": cy,
            "controller.r_roll": self._gyro_rad[0], "controller.r_pitch": self._gyro_rad[1],
            "controller.r_yaw": self._gyro_rad[2],
            "controller.actuatorThrust": self.actuator_thrust,
            "controller.roll": self.roll_desired, "controller.pitch": self.pitch_desired,
            "controller.yaw": self.yaw_desired,
            "controller.rollRate": self.rate_desired.roll,
            "controller.pitchRate": self.rate_desired.pitch,
            "controller.yawRate": self.rate_desired.yaw,
        }

    def params(self) -> dict[str, float]:
        """Every tunable by firmware name (``group.name``), in firmware TOC order."""
        return {name: get_param(self.config, name) for name in PARAM_TABLE}

    def set_param(self, name: str, value: float) -> None:
        """Set one tunable by firmware name; ConfigError for an unknown name or bad value.

        Gains and limits act on the next update; filter settings at the next :meth:`reset`.
        """
        set_param(self.config, name, value)

    @staticmethod
    def param_types() -> dict[str, str]:
        """Firmware type of every tunable: ``float``, ``uint16`` or ``int8``."""
        return {name: typ for name, (_, _, typ) in PARAM_TABLE.items()}


__all__ = ["PidController", "PidParams", "legacy_attitude_deg", "setpoint_modes",
           "rate_do_execute", "cap_angle"]
