"""The firmware's stabilizer chain: gyro filter → controller → power distribution.

``stabilizer.c`` runs at 1 kHz: each tick the gyro sample is low-pass filtered, the selected
controller runs when its rate divides the tick (Mellinger and Lee 500 Hz; PID attitude 500 Hz
and position 100 Hz; Brescianini rates 1 kHz and position 100 Hz), and the power distribution
turns the last control output into motor PWM in the output's mode: legacy (PID, Mellinger:
PWM thrust and int16 torques) or force/torque (Lee, Brescianini: N and N·m).
:class:`Stabilizer` does the same on the simulation clock, for one drone on floats or for a
batch on arrays.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cfrl.control.filters import Lpf2p
from cfrl.control.gains import FIRMWARE_DEFAULTS, MellingerGains
from cfrl.control.mellinger import ControlOutput, MellingerState, mellinger_step
from cfrl.control.ops import SCALAR, ScalarOps
from cfrl.control.power import power_distribution, power_distribution_force_torque
from cfrl.control.setpoint import Mode, Setpoint
from cfrl.errors import ConfigError

MAIN_LOOP_HZ = 1000
_ZERO_SETPOINT = Setpoint(mode=Mode.HOLD_Z, thrust_given=True)
"""``setpoint_t`` all zero as the Mellinger reads it: every mode disabled, thrust 0."""
_LEE_ZERO = Setpoint(mode=Mode.STOP)
"""``setpoint_t`` all zero as the Lee and the Brescianini read it (no ``fw_modes``: every mode
disabled)."""
CONTROLLERS = {"pid": 1, "mellinger": 2, "brescianini": 4, "lee": 5}
"""Controller names and their ``stabilizer.controller`` values (and ``oot``, the out-of-tree
controller :attr:`Stabilizer.oot`, where the simulated firmware loaded one)."""
KERNEL_CONTROLLERS = ("pid", "mellinger")
"""The controllers the batched closed loop (:mod:`cfrl.sim.kernel`) runs: the Lee port is one
drone's, float32 scalar by scalar, and flies in the simulated firmware only."""


class Stabilizer:
    """One firmware stabilizer (or a batch of them when ``ops`` is BATCH).

    Call :meth:`tick` once per millisecond with the raw gyro (deg/s) and the state estimate;
    it returns motor PWM (m1, m2, m3, m4).  :mod:`cfrl.sim.kernel` and the simulated firmware
    both drive it this way, one tick per millisecond.
    """

    def __init__(self, controller: str = "mellinger", gains: MellingerGains | Any = FIRMWARE_DEFAULTS,
                 ops: ScalarOps | Any = SCALAR) -> None:
        self.ops = ops
        self.gains = gains
        self.gyro_lpf = [Lpf2p(), Lpf2p(), Lpf2p()]
        self.gyro_lpf_xyz = Lpf2p()
        """A batch's filter: the same biquad on (N, 3) samples, all three axes in one pass."""
        self.gyro_dps: list[Any] = [0.0, 0.0, 0.0]
        self.mel = MellingerState()
        self._pid: Any = None
        self._lee: Any = None
        self._brescianini: Any = None
        self.tick_count = 0
        self.last: Any = ControlOutput(0.0, 0.0, 0.0, 0.0)
        """The last ``control_t``: a legacy :class:`ControlOutput` or the Lee's force/torque one."""
        self._pwm: tuple = ()
        self._pwm_of: ControlOutput | None = None
        self.controller = ""
        self.oot: Any = None
        """The out-of-tree controller (``oot(gyro_dps, tick)`` → ControlOutput; it reads the
        setpoint and state itself: :mod:`cfrl.firmware.oot`), or None."""
        self.select(controller)

    def select(self, controller: str) -> None:
        """Switch controller by name (a key of :data:`CONTROLLERS`, or ``oot`` where an app is
        loaded), as ``stabilizer.controller``."""
        if controller not in CONTROLLERS and not (controller == "oot" and self.oot is not None):
            raise ConfigError(f"unknown controller {controller!r}; choose one of "
                              f"{', '.join(CONTROLLERS)}")
        if controller == self.controller:
            return
        self.controller = controller
        if controller == "oot":
            # controllerOutOfTreeInit only: the PID's loops (which the app may call) keep
            # their memory, as attitudeControllerInit's isInit guard keeps it
            self.oot.init()
            return
        if controller == "pid" and self._pid is None:
            from cfrl.control.pid import PidController

            self._pid = PidController()
        self.reset()

    @property
    def pid(self) -> Any:
        """The PID controller (its parameters are the firmware's pid_* groups)."""
        if self._pid is None:
            from cfrl.control.pid import PidController

            self._pid = PidController()
        return self._pid

    @property
    def lee(self) -> Any:
        """The Lee controller (its parameters are the firmware's ``ctrlLee`` group)."""
        if self._lee is None:
            from cfrl.control.lee import LeeController

            self._lee = LeeController()
        return self._lee

    @property
    def brescianini(self) -> Any:
        """The Brescianini controller (its parameters are the firmware's ``ctrlAtt`` group)."""
        if self._brescianini is None:
            from cfrl.control.brescianini import BrescianiniController

            self._brescianini = BrescianiniController()
        return self._brescianini

    def reset(self) -> None:
        """Controller memory back to power-on (integrators, previous rates)."""
        self.mel = MellingerState()
        if self._pid is not None:
            self._pid.reset()
        if self._lee is not None:
            self._lee.init()
        self.last = ControlOutput(0.0, 0.0, 0.0, 0.0)

    def imu(self, gyro_dps: Any) -> None:
        """Filter one 1 kHz gyro sample (deg/s, body x, y, z)."""
        if isinstance(gyro_dps, np.ndarray) and gyro_dps.ndim == 2:
            out = self.gyro_lpf_xyz.apply(gyro_dps)
            self.gyro_dps = [out[:, 0], out[:, 1], out[:, 2]]
            return
        c = self.ops.col
        self.gyro_dps = [self.gyro_lpf[i].apply(c(gyro_dps, i)) for i in range(3)]

    def _control(self, sp: Setpoint, pos: Any, vel: Any, quat: Any) -> None:
        if self.controller == "oot":
            # called on every tick, the zeroed setpoint included, as controller() is
            self.last = self.oot(self.gyro_dps, self.tick_count)
            return
        if self.controller in ("lee", "brescianini"):
            # they read the firmware's modes themselves, the zeroed setpoint's included (the
            # Lee's z-disabled, thrust-0 branch: zero output, integrators reset; the
            # Brescianini's zero output); the Lee's odd ticks hold
            ctrl = self.lee if self.controller == "lee" else self.brescianini
            out = ctrl.update(_LEE_ZERO if sp.mode == Mode.STOP else sp, pos, vel, quat,
                              self.gyro_dps, self.tick_count)
            if out is not None:
                self.last = out
            return
        if sp.mode == Mode.STOP:
            if self.controller == "pid":
                # the firmware runs the PID on the zero setpoint too, which re-initialises it
                # (on an odd tick its output still holds the last attitude-rate thrust)
                self.last = self._pid.update(sp, pos, vel, quat, self.gyro_dps, self.tick_count)
                return
            # stabilizer.c runs the controller on every tick, the zeroed setpoint included:
            # the Mellinger's hold-z branch with thrust 0 gives zero torques, resets its
            # integrators and still records the gyro rates its next D term differentiates
            sp = _ZERO_SETPOINT
        if self.controller == "mellinger":
            if self.tick_count % 2 == 0:
                self.last = mellinger_step(self.gains, self.mel, sp, pos, vel, quat,
                                           self.gyro_dps, self.ops)
        else:
            self.last = self._pid.update(sp, pos, vel, quat, self.gyro_dps, self.tick_count)

    def tick(self, sp: Setpoint, pos: Any, vel: Any, quat: Any, gyro_dps: Any) -> tuple:
        """One 1 kHz stabilizer tick; returns motor PWM (m1, m2, m3, m4)."""
        self.imu(gyro_dps)
        self._control(sp, pos, vel, quat)
        self.tick_count += 1
        o = self.last
        # a tick whose controller did not run holds its output, and the PID's odd ticks
        # return the held values anew: the same output gives the same PWM
        if o is not self._pwm_of and not (self.ops is SCALAR and self._pwm_of is not None
                                          and _same(o, self._pwm_of)):
            if isinstance(o, ControlOutput):
                self._pwm = power_distribution(o.thrust, o.roll, o.pitch, o.yaw, ops=self.ops)
            else:  # controlModeForceTorque
                self._pwm = power_distribution_force_torque(o.thrust_si, o.torque_x, o.torque_y,
                                                            o.torque_z)
            self._pwm_of = o
        return self._pwm


def _same(a: Any, b: Any) -> bool:
    """Equal outputs of one drone (floats; NaN never equal, so it is recomputed)."""
    if not isinstance(a, ControlOutput) or not isinstance(b, ControlOutput):
        return False
    return a.thrust == b.thrust and a.roll == b.roll and a.pitch == b.pitch and a.yaw == b.yaw
