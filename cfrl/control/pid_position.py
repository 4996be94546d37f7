"""A port of the firmware's position and velocity PID loops (``position_controller_pid.c``).

Both loops run at 100 Hz (dt 0.01 s).  x and y are controlled in the body-yaw-aligned frame:
the position setpoint and the estimate are rotated by the estimated yaw before the position
PIDs, which give a desired velocity clamped to 1.1·xVelMax (z: 1.1·max(zVelMax, 0.5)); the
velocity PIDs then give pitch = −PID(vx) and roll = −PID(vy) in degrees, clamped to ±pLimit /
±rLimit, and thrust = 1000·PID(vz) + thrustBase, floored at thrustMin and clamped to
0..65535.  Position setpoints give no velocity feed-forward: only absolute axes run a position
PID, velocity axes feed the velocity PID directly (world velocities are rotated into the
body-yaw frame unless the setpoint says they already are).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from cfrl.control.pid_core import PidObject, constrain
from cfrl.control.pid_params import POSITION_RATE_HZ, PidParams

POSITION_DT = 1.0 / POSITION_RATE_HZ
"""s, fixed period of the position and velocity loops."""

RP_LIMIT_OVERHEAD = 1.10
VEL_MAX_OVERHEAD = 1.10
THRUST_SCALE = 1000.0
"""PWM counts per unit of velocity-z PID output."""
UINT16_MAX = 65535

# D-term filters of the six PIDs (platform_defaults.h; not parameters in the firmware)
POS_FILT_ENABLE = True
VEL_FILT_ENABLE = True
POS_FILT_CUTOFF_HZ = 20.0
VEL_FILT_CUTOFF_HZ = 20.0
POS_Z_FILT_ENABLE = True
VEL_Z_FILT_ENABLE = True
POS_Z_FILT_CUTOFF_HZ = 20.0
VEL_Z_FILT_CUTOFF_HZ = 20.0


class StabMode(IntEnum):
    """``stab_mode_t``: how the setpoint gives one axis."""

    DISABLE = 0
    ABS = 1
    VELOCITY = 2


@dataclass(frozen=True)
class SetpointModes:
    """``setpoint_mode_t``: one :class:`StabMode` per axis (x, y, z, roll, pitch, yaw, quat)."""

    x: StabMode = StabMode.DISABLE
    y: StabMode = StabMode.DISABLE
    z: StabMode = StabMode.DISABLE
    roll: StabMode = StabMode.DISABLE
    pitch: StabMode = StabMode.DISABLE
    yaw: StabMode = StabMode.DISABLE
    quat: StabMode = StabMode.DISABLE


@dataclass(frozen=True)
class PositionTarget:
    """What the position controller reads of a setpoint: positions m, velocities m/s."""

    modes: SetpointModes
    x: float
    y: float
    z: float
    vx: float
    vy: float
    vz: float
    velocity_body: bool = False


class PositionPid:
    """The six PID objects of the position and velocity loops, gains shared with ``params``."""

    def __init__(self, params: PidParams) -> None:
        self.params = params
        dt = POSITION_DT
        self.pid_x = PidObject(params.pos_x, dt)
        self.pid_y = PidObject(params.pos_y, dt)
        self.pid_z = PidObject(params.pos_z, dt)
        self.pid_vx = PidObject(params.vel_x, dt)
        self.pid_vy = PidObject(params.vel_y, dt)
        self.pid_vz = PidObject(params.vel_z, dt)
        # body-yaw-aligned state (the firmware logs these as posCtl.bodyX & co)
        self.state_body_x = self.state_body_y = 0.0
        self.state_body_vx = self.state_body_vy = 0.0
        self.init()

    def init(self) -> None:
        """``positionControllerInit``: every PID cleared with its D filter set up."""
        hz, dt = POSITION_RATE_HZ, POSITION_DT
        self.pid_x.init(0.0, dt, hz, POS_FILT_CUTOFF_HZ, POS_FILT_ENABLE)
        self.pid_y.init(0.0, dt, hz, POS_FILT_CUTOFF_HZ, POS_FILT_ENABLE)
        self.pid_z.init(0.0, dt, hz, POS_Z_FILT_CUTOFF_HZ, POS_Z_FILT_ENABLE)
        self.pid_vx.init(0.0, dt, hz, VEL_FILT_CUTOFF_HZ, VEL_FILT_ENABLE)
        self.pid_vy.init(0.0, dt, hz, VEL_FILT_CUTOFF_HZ, VEL_FILT_ENABLE)
        self.pid_vz.init(0.0, dt, hz, VEL_Z_FILT_CUTOFF_HZ, VEL_Z_FILT_ENABLE)

    @staticmethod
    def _run(pid: PidObject, measured: float, setpoint: float) -> float:
        # runPid
        pid.desired = setpoint
        return pid.update(measured)

    def position(self, sp: PositionTarget, pos: tuple[float, float, float],
                 vel: tuple[float, float, float], yaw_deg: float) -> tuple[float, float, float]:
        """``positionController``: returns (thrust PWM, desired roll deg, desired pitch deg).

        ``pos`` m and ``vel`` m/s are the world-frame estimate, ``yaw_deg`` its yaw.
        """
        p = self.params
        self.pid_x.output_limit = p.x_vel_max * VEL_MAX_OVERHEAD
        self.pid_y.output_limit = p.y_vel_max * VEL_MAX_OVERHEAD
        # the firmware keeps at least 0.5 m/s here so that ROS's landing detector does not trip
        self.pid_z.output_limit = max(p.z_vel_max, 0.5) * VEL_MAX_OVERHEAD

        yaw = yaw_deg * math.pi / 180.0
        cosyaw, sinyaw = math.cos(yaw), math.sin(yaw)
        setp_body_x = sp.x * cosyaw + sp.y * sinyaw
        setp_body_y = -sp.x * sinyaw + sp.y * cosyaw
        self.state_body_x = pos[0] * cosyaw + pos[1] * sinyaw
        self.state_body_y = -pos[0] * sinyaw + pos[1] * cosyaw

        vx, vy, vz = sp.vx, sp.vy, sp.vz
        if sp.modes.x == StabMode.ABS:
            vx = self._run(self.pid_x, self.state_body_x, setp_body_x)
        elif not sp.velocity_body:
            vx = sp.vx * cosyaw + sp.vy * sinyaw
        if sp.modes.y == StabMode.ABS:
            vy = self._run(self.pid_y, self.state_body_y, setp_body_y)
        elif not sp.velocity_body:
            vy = sp.vy * cosyaw - sp.vx * sinyaw
        if sp.modes.z == StabMode.ABS:
            vz = self._run(self.pid_z, pos[2], sp.z)
        return self.velocity((vx, vy, vz), vel, yaw_deg)

    def velocity(self, sp_vel: tuple[float, float, float], vel: tuple[float, float, float],
                 yaw_deg: float) -> tuple[float, float, float]:
        """``velocityController``: body-yaw x/y and world z velocity setpoint (m/s) →
        (thrust PWM, desired roll deg, desired pitch deg)."""
        p = self.params
        self.pid_vx.output_limit = p.p_limit * RP_LIMIT_OVERHEAD
        self.pid_vy.output_limit = p.r_limit * RP_LIMIT_OVERHEAD
        # UINT16_MAX / 2 is integer division in C: 32767, so the limit is 32.767
        self.pid_vz.output_limit = (UINT16_MAX // 2) / THRUST_SCALE

        yaw = yaw_deg * math.pi / 180.0
        cosyaw, sinyaw = math.cos(yaw), math.sin(yaw)
        self.state_body_vx = vel[0] * cosyaw + vel[1] * sinyaw
        self.state_body_vy = -vel[0] * sinyaw + vel[1] * cosyaw

        # forward velocity needs nose down (negative legacy pitch); leftward needs negative roll
        pitch = -self._run(self.pid_vx, self.state_body_vx, sp_vel[0])
        roll = -self._run(self.pid_vy, self.state_body_vy, sp_vel[1])
        roll = constrain(roll, -p.r_limit, p.r_limit)
        pitch = constrain(pitch, -p.p_limit, p.p_limit)

        thrust_raw = self._run(self.pid_vz, vel[2], sp_vel[2])
        thrust = thrust_raw * THRUST_SCALE + p.thrust_base
        if thrust < p.thrust_min:
            thrust = float(p.thrust_min)
        thrust = constrain(thrust, 0.0, float(UINT16_MAX))
        return thrust, roll, pitch

    def reset_all_pid(self, x: float, y: float, z: float) -> None:
        """``positionControllerResetAllPID``: position PIDs from the world position (as the
        firmware does, though x/y measure the body-yaw frame), velocity PIDs from 0."""
        self.pid_x.reset(x)
        self.pid_y.reset(y)
        self.pid_z.reset(z)
        self.pid_vx.reset(0.0)
        self.pid_vy.reset(0.0)
        self.pid_vz.reset(0.0)

    def reset_all_filters(self) -> None:
        """``positionControllerResetAllfilters``: fresh zero-state D filters."""
        hz = POSITION_RATE_HZ
        self.pid_x.filter_reset(hz, POS_FILT_CUTOFF_HZ, POS_FILT_ENABLE)
        self.pid_y.filter_reset(hz, POS_FILT_CUTOFF_HZ, POS_FILT_ENABLE)
        self.pid_z.filter_reset(hz, POS_Z_FILT_CUTOFF_HZ, POS_Z_FILT_ENABLE)
        self.pid_vx.filter_reset(hz, VEL_FILT_CUTOFF_HZ, VEL_FILT_ENABLE)
        self.pid_vy.filter_reset(hz, VEL_FILT_CUTOFF_HZ, VEL_FILT_ENABLE)
        self.pid_vz.filter_reset(hz, VEL_Z_FILT_CUTOFF_HZ, VEL_Z_FILT_ENABLE)
