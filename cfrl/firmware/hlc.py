"""The high-level commander (CRTP port 8), as ``crtp_commander_high_level.c``.

Commands: set group mask (0), stop (3), go-to (4, and v2 12), take-off and land (1, 2 and
v2 7, 8), take-off / land with velocity (9, 10), define trajectory (6: id, location, type,
offset, pieces) and start trajectory (5, and v2 13: relative position, relative yaw,
reversed, id, time scale) over the trajectory memory (:mod:`cfrl.firmware.pptraj`).  Each
command is answered ``[cmd, byte1, byte2, result]`` as the firmware's task does; a truncated
command is answered with ENOEXEC and changes nothing.  Spiral (11) is refused with ENOEXEC
(not simulated).

While the supervisor does not allow flight the commander is blocked (moves refused with
EBUSY, a running move stopped).  It runs at 100 Hz and, when not stopped or disabled, writes
its setpoint at the high-level priority.  Positions m, yaw rad on the wire.
"""

from __future__ import annotations

import errno
import math
import struct

import numpy as np

from cfrl.firmware.commander import FwSetpoint, StabMode
from cfrl.firmware.crtp import Packet, reply
from cfrl.firmware.planner import Planner, PlanState, TrajPoint
from cfrl.firmware.pptraj import (
    LOCATION_MEM,
    TYPE_POLY4D,
    TYPE_POLY4D_COMPRESSED,
    Compressed,
    Definition,
    Piecewise,
    TrajectoryMemory,
    normalize_radians,
)

CMD_SET_GROUP_MASK = 0
CMD_TAKEOFF = 1
CMD_LAND = 2
CMD_STOP = 3
CMD_GO_TO = 4
CMD_TAKEOFF_2 = 7
CMD_LAND_2 = 8
CMD_TAKEOFF_WITH_VELOCITY = 9
CMD_LAND_WITH_VELOCITY = 10
CMD_GO_TO_2 = 12
CMD_START_TRAJECTORY = 5
CMD_DEFINE_TRAJECTORY = 6
CMD_START_TRAJECTORY_2 = 13

_FORMATS = {
    CMD_SET_GROUP_MASK: "<B",
    CMD_TAKEOFF: "<Bff",
    CMD_LAND: "<Bff",
    CMD_STOP: "<B",
    CMD_GO_TO: "<BBfffff",
    CMD_TAKEOFF_2: "<Bff?f",
    CMD_LAND_2: "<Bff?f",
    CMD_TAKEOFF_WITH_VELOCITY: "<Bf?f?f",
    CMD_LAND_WITH_VELOCITY: "<Bf?f?f",
    CMD_GO_TO_2: "<BBBfffff",
    CMD_START_TRAJECTORY: "<BBBBf",
    CMD_DEFINE_TRAJECTORY: "<BBBIB",
    CMD_START_TRAJECTORY_2: "<BBBBBf",
}
RATE_HZ = 100
NUM_DEFINITIONS = 31
"""Trajectory definitions the commander holds (crtp_commander_high_level.h:49
NUM_TRAJECTORY_DEFINITIONS); defining an id at or past it is refused with ENOEXEC
(crtp_commander_high_level.c:815-817)."""


class HighLevelCommander:
    """The planner plus the state it starts moves from."""

    def __init__(self) -> None:
        self.planner = Planner()
        self.traj_memory = TrajectoryMemory()
        self.definitions: dict[int, Definition] = {}
        self.group_mask = 0
        self.takeoff_velocity = 0.5
        self.landing_velocity = 0.5
        self.blocked = False
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.yaw = 0.0

    def tell_state(self, pos: np.ndarray, vel: np.ndarray, yaw_rad: float) -> None:
        """Start later moves from this state (estimate: m, m/s, rad)."""
        self.pos, self.vel, self.yaw = np.array(pos, float), np.array(vel, float), yaw_rad

    def block(self, do_block: bool) -> None:
        """``crtpCommanderBlock``: while flight is not allowed, stop moves and refuse new ones."""
        if do_block and not self.blocked and not (self.planner.disabled or self.planner.stopped):
            self.planner.stop()
        self.blocked = do_block

    def _in_group(self, mask: int) -> bool:
        return mask == 0 or (self.group_mask & mask) != 0

    def handle(self, pk: Packet, t: float) -> Packet | None:
        """Run one command at onboard time ``t`` (s); returns the reply."""
        if not pk.data:
            return None
        cmd = pk.data[0]
        fmt = _FORMATS.get(cmd)
        if fmt is None:
            result = errno.ENOEXEC
        elif len(pk.data) - 1 < struct.calcsize(fmt):
            result = errno.ENOEXEC
        else:
            args = struct.unpack_from(fmt, pk.data, 1)
            result = self._run(cmd, args, t)
        head = (pk.data + b"\0\0\0")[:3]
        return reply(pk, head + bytes((result & 0xFF,)))

    def _run(self, cmd: int, a: tuple, t: float) -> int:
        if cmd == CMD_SET_GROUP_MASK:
            self.group_mask = a[0]
            return 0
        if cmd == CMD_STOP:
            if self._in_group(a[0]):
                self.planner.stop()
            return 0
        if cmd == CMD_DEFINE_TRAJECTORY:
            traj_id, location, kind, offset, n_pieces = a
            if traj_id >= NUM_DEFINITIONS:
                return errno.ENOEXEC
            self.definitions[traj_id] = Definition(location, kind, offset, n_pieces)
            return 0
        if self.blocked:
            return errno.EBUSY
        if not self._in_group(a[0]):
            return 0
        p = self.planner
        if cmd in (CMD_TAKEOFF, CMD_TAKEOFF_2, CMD_TAKEOFF_WITH_VELOCITY):
            height, goal_yaw, duration = self._vertical_args(cmd, a, up=True)
            return p.takeoff(self.pos, self.yaw, height, goal_yaw, duration, t)
        if cmd in (CMD_LAND, CMD_LAND_2, CMD_LAND_WITH_VELOCITY):
            height, goal_yaw, duration = self._vertical_args(cmd, a, up=False)
            return p.land(self.pos, self.yaw, height, goal_yaw, duration, t)
        if cmd in (CMD_GO_TO, CMD_GO_TO_2):
            if cmd == CMD_GO_TO:
                _, relative, x, y, z, yaw, duration = a
                linear = False
            else:
                _, relative, linear, x, y, z, yaw, duration = a
            if p.disabled or p.stopped:
                start = TrajPoint(pos=self.pos.copy(), vel=self.vel.copy(), acc=np.zeros(3),
                                  yaw=self.yaw)
            else:
                start = p.current(t) or TrajPoint(self.pos.copy(), self.vel.copy(),
                                                  np.zeros(3), self.yaw)
            return p.go_to(start, bool(relative), bool(linear), np.array([x, y, z]), yaw,
                           duration, t)
        if cmd in (CMD_START_TRAJECTORY, CMD_START_TRAJECTORY_2):
            if cmd == CMD_START_TRAJECTORY:
                _, relative, reversed_, traj_id, timescale = a
                relative_yaw = 0
            else:
                _, relative, relative_yaw, reversed_, traj_id, timescale = a
            return self._start_trajectory(traj_id, bool(relative), bool(relative_yaw),
                                          bool(reversed_), timescale, t)
        return errno.ENOEXEC

    def _start_trajectory(self, traj_id: int, relative: bool, relative_yaw: bool,
                          reversed_: bool, timescale: float, t: float) -> int:
        d = self.definitions.get(traj_id)
        if d is None or d.location != LOCATION_MEM:
            return 0  # the firmware ignores an undefined id
        mem = self.traj_memory.data
        if d.kind == TYPE_POLY4D:
            traj = Piecewise.from_memory(mem, d.offset, d.n_pieces, t, timescale, reversed_)
            if relative:
                start = traj.eval(t)[0]
                traj.shift = self.pos - start[:3]
                if relative_yaw:
                    # shortest signed angle from the trajectory's start yaw to the current yaw
                    traj.shift_yaw = normalize_radians(
                        normalize_radians(self.yaw) - normalize_radians(float(start[3])))
            return self.planner.start_trajectory(traj)
        if d.kind == TYPE_POLY4D_COMPRESSED:
            if timescale != 1.0 or reversed_:
                return errno.ENOEXEC
            comp = Compressed.from_memory(mem, d.offset, t)
            if relative:
                comp.shift = self.pos - comp.eval(t)[0][:3]
            return self.planner.start_trajectory(comp)
        return 0

    def _vertical_args(self, cmd: int, a: tuple, up: bool) -> tuple[float, float, float]:
        if cmd in (CMD_TAKEOFF, CMD_LAND):
            _, height, duration = a
            return height, 0.0, duration
        if cmd in (CMD_TAKEOFF_2, CMD_LAND_2):
            _, height, yaw, use_current, duration = a
            return height, (self.yaw if use_current else yaw), duration
        _, height, relative, yaw, use_current, velocity = a
        if relative:
            height = self.pos[2] + height if up else self.pos[2] - height
        default = self.takeoff_velocity if up else self.landing_velocity
        v = velocity if velocity > 0 else default
        duration = abs(height - self.pos[2]) / v if v > 0 else 0.0
        return height, (self.yaw if use_current else yaw), duration

    def setpoint(self, t: float, pos: np.ndarray, vel: np.ndarray,
                 yaw_rad: float) -> FwSetpoint | None:
        """The commander's output at ``t`` given the estimate, or None (no setpoint).

        Stopped: the all-zero setpoint (motors off) and the state is remembered for the next
        move; disabled: None; flying: the move's point at ``t``.
        """
        p = self.planner
        if p.disabled or p.stopped:
            self.tell_state(pos, vel, yaw_rad)
            return FwSetpoint() if p.stopped else None
        pt = p.current(t)
        if pt is None:
            p.disable()
            return None
        self.pos, self.vel, self.yaw = pt.pos.copy(), pt.vel.copy(), pt.yaw
        a = StabMode.ABS
        return FwSetpoint(
            pos=pt.pos.tolist(), vel=pt.vel.tolist(), acc=pt.acc.tolist(),
            jerk=pt.jerk.tolist(), yaw=math.degrees(pt.yaw), roll_rate=math.degrees(pt.omega[0]),
            pitch_rate=math.degrees(pt.omega[1]), yaw_rate=math.degrees(pt.omega[2]),
            mode_x=a, mode_y=a, mode_z=a, mode_yaw=a)

    @property
    def active(self) -> bool:
        """Flying or landing (supervisor info bit 8)."""
        return self.planner.state in (PlanState.FLYING, PlanState.LANDING)
