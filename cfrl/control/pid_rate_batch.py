"""The firmware PID's attitude-rate mode for a batch of drones (numpy arrays).

What ``controller_pid.c`` does with a setpoint whose roll and pitch are in rate mode
(``modeVelocity``), yaw is a rate and z is disabled — what cflib's
``send_setpoint_manual(..., rate=True)`` (generic commander type 11) asks for:

- the thrust is the setpoint's, in PWM counts;
- roll and pitch rates are the setpoint's (pitch in the legacy sign, as the rate loop gets
  −gyro y); the yaw rate is integrated into a yaw target (wrapped to ±180°) that the yaw
  attitude PID holds, and that PID's output is the desired yaw rate;
- the three rate PIDs (``pid.c``: derivative on the measurement, integrator clamped to
  ``±iLimit`` and updated before use, feed-forward on the desired value) turn rate errors into
  int16 commands saturated to ±32767 and truncated toward zero; ``control.yaw = −yaw``;
- the legacy power distribution makes motor PWM.

It runs at 500 Hz (``ATTITUDE_RATE_HZ``) on the gyro after the firmware's 80 Hz low-pass (fed
at 1 kHz, two samples per 500 Hz step, as :mod:`cfrl.sim.kernel` runs the stabilizer: both
ticks of a 2 ms physics step see one sample).  The scalar port
(:class:`cfrl.control.pid.PidController`, checked against the firmware's C) is the
reference: a test flies both on the same states.  Only this mode is batched, for training
low-level policies fast; filters on the D terms (off by default in the firmware) are not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cfrl.control.filters import Lpf2p
from cfrl.control.ops import BATCH
from cfrl.control.pid_attitude import (
    ATTITUDE_UPDATE_DT,
    ROLL_RATE_INTEGRATION_LIMIT,
    YAW_INTEGRATION_LIMIT,
    YAW_RATE_INTEGRATION_LIMIT,
)
from cfrl.control.pid_params import PidParams
from cfrl.control.power import power_distribution
from cfrl.errors import ConfigError
from cfrl.geometry import RAD2DEG, yaw_from_quat

_INT16 = 32767.0
_DT_F32 = np.float32(ATTITUDE_UPDATE_DT)
"""``ATTITUDE_UPDATE_DT`` as the firmware's float, s."""


def _wrap180_once(a: np.ndarray) -> np.ndarray:
    """pid.c's single wrap into ±180° (not a loop)."""
    return np.where(a > 180.0, a - 360.0, np.where(a < -180.0, a + 360.0, a))


def _cap_angle(a: np.ndarray) -> np.ndarray:
    """``capAngle``: wrap into [−180, 180] degrees.  The firmware loops; one wrap is the same
    here, where the argument is a wrapped angle plus at most one 500 Hz step of yaw rate."""
    return _wrap180_once(a)


def legacy_yaw_deg(quat: np.ndarray) -> np.ndarray:
    """Yaw, degrees, of quaternions (n, 4) x, y, z, w, as the PID's attitude estimate."""
    x, y, z, w = quat.T
    return yaw_from_quat(x, y, z, w, np.arctan2) * RAD2DEG


@dataclass
class _Pid:
    """PID axes for n drones (``PidObject`` without the D filter): one axis with float gains
    and state (n,), or several side by side with gains (k,) and state (n, k), every element
    computed as the one-axis form computes it (the same doubles)."""

    kp: float | np.ndarray
    ki: float | np.ndarray
    kd: float | np.ndarray
    kff: float | np.ndarray
    i_limit: float | np.ndarray
    n: int
    width: int = 0
    """0: one axis, state (n,); k: k axes, state (n, k)."""

    def __post_init__(self) -> None:
        shape = (self.n, self.width) if self.width else (self.n,)
        self.prev = np.zeros(shape)
        self.integ = np.zeros(shape)

    def reset(self, rows: np.ndarray, actual: np.ndarray) -> None:
        self.prev[rows] = actual[rows]
        self.integ[rows] = 0.0

    def update(self, desired: np.ndarray, measured: np.ndarray, yaw: bool = False) -> np.ndarray:
        dt = ATTITUDE_UPDATE_DT
        err = desired - measured
        delta = -(measured - self.prev)
        if yaw:
            err = _wrap180_once(err)
            delta = _wrap180_once(delta)
        deriv = delta / dt
        np.copyto(deriv, 0.0, where=np.isnan(deriv))  # pid.c: a NaN derivative counts as 0
        self.integ = np.clip(self.integ + err * dt, -self.i_limit, self.i_limit)
        self.prev = measured
        return self.kp * err + self.kd * deriv + self.ki * self.integ + self.kff * desired


_LEGACY_PITCH = np.array([1.0, -1.0, 1.0])
"""The rate loop's legacy pitch sign: desired −q against −gyro y (a sign flip is exact)."""


class BatchRateController:
    """The firmware's PID in attitude-rate mode for ``n`` drones.

    :meth:`step_500hz` takes the thrust (PWM counts), the desired body rates (deg/s: roll,
    pitch in the *standard* sign, + nose down about body y, and yaw), the attitude
    quaternions and the raw gyro (deg/s, body x, y, z) and returns motor PWM (n, 4).
    """

    def __init__(self, n: int, params: PidParams | None = None) -> None:
        p = params if params is not None else PidParams()
        if p.rate_filt_enable or p.att_filt_enable:
            raise ConfigError("the batched rate loop does not model the PID's D-term filters")
        self.n = n
        # the roll, pitch and yaw rate PIDs side by side (state (n, 3)): a third of the numpy
        # calls per 500 Hz step, which is what a small batch (an evaluation's few drones) pays
        axes = (p.roll_rate, p.pitch_rate, p.yaw_rate)
        self.rate = _Pid(*(np.array([getattr(g, k) for g in axes]) for k in ("kp", "ki", "kd", "kff")),
                         np.array([ROLL_RATE_INTEGRATION_LIMIT, ROLL_RATE_INTEGRATION_LIMIT,
                                   YAW_RATE_INTEGRATION_LIMIT]), n, width=3)
        g = p.yaw
        self.yaw = _Pid(g.kp, g.ki, g.kd, g.kff, YAW_INTEGRATION_LIMIT, n)
        self.yaw_max_delta = np.float32(p.yaw_max_delta)
        self.yaw_desired = np.zeros(n, dtype=np.float32)
        """deg, float32 as the firmware's ``attitudeDesired.yaw``."""
        self._fresh = np.ones(n, dtype=bool)
        """Drones whose next step is the first in rate mode: the firmware re-initialises its
        PIDs on a change of setpoint modes, from the attitude of that tick."""
        self.lpf = Lpf2p()
        """The gyro's three axes in one filter (state (n, 3))."""
        self.lpf.d1, self.lpf.d2 = np.zeros((n, 3)), np.zeros((n, 3))

    def reset(self, rows: np.ndarray, quat: np.ndarray) -> None:
        """Power-on memory for the drones in ``rows`` (bool (n,)), sitting at ``quat``.

        As the firmware leaves it after ticks with zero thrust: the yaw target is the
        estimated yaw, the yaw PID's previous measurement the yaw, the rate PIDs' 0, every
        integrator and the gyro filter empty.
        """
        self.reset_pids(rows, quat)
        self._fresh[rows] = True
        self.lpf.d1[rows] = 0.0
        self.lpf.d2[rows] = 0.0

    def reset_pids(self, rows: np.ndarray, quat: np.ndarray, keep_target: bool = False) -> None:
        """``controllerPidReinitialize`` (and, unless ``keep_target``, the yaw target taken
        from the estimate, as a zero-thrust tick does)."""
        yaw = legacy_yaw_deg(quat)
        if not keep_target:
            self.yaw_desired[rows] = yaw[rows]
        self.yaw.reset(rows, yaw)
        self.rate.reset(rows, np.zeros((self.n, 3)))

    def step_500hz(self, thrust: np.ndarray, rates_dps: np.ndarray, quat: np.ndarray,
                   gyro_dps: np.ndarray) -> np.ndarray:
        """One 500 Hz control step (two 1 kHz gyro samples of the same state); PWM (n, 4)."""
        # the even tick filters its sample, then the controller runs; the odd tick only filters
        g = self.lpf.apply(gyro_dps)
        if self._fresh.any():
            self.reset_pids(self._fresh, quat, keep_target=True)
            self._fresh[:] = False
        yaw = legacy_yaw_deg(quat)
        # the yaw target in float32, each step rounded as the firmware's (and the scalar
        # port's): in double its rounding would accumulate over a flight
        yaw32 = yaw.astype(np.float32)
        step = rates_dps[:, 2].astype(np.float32) * _DT_F32
        yd = _cap_angle(self.yaw_desired + step)
        if self.yaw_max_delta != 0.0:
            d = _cap_angle(yd - yaw32)
            yd = np.where(d > self.yaw_max_delta, yaw32 + self.yaw_max_delta,
                          np.where(d < -self.yaw_max_delta, yaw32 - self.yaw_max_delta, yd))
        self.yaw_desired = _cap_angle(yd)
        yaw_rate_des = self.yaw.update(self.yaw_desired, yaw, yaw=True)
        desired = np.stack([rates_dps[:, 0], -rates_dps[:, 1], yaw_rate_des], axis=1)
        out = np.trunc(np.clip(self.rate.update(desired, g * _LEGACY_PITCH), -_INT16, _INT16))
        roll, pitch, yaw_cmd = out[:, 0], out[:, 1], out[:, 2]
        zero = np.asarray(thrust) == 0.0
        m = power_distribution(thrust, np.where(zero, 0.0, roll), np.where(zero, 0.0, pitch),
                               np.where(zero, 0.0, -yaw_cmd), ops=BATCH)
        self.lpf.apply(gyro_dps)
        if zero.any():
            # zero thrust re-initialises the PIDs and takes the estimated yaw as the target
            self.reset_pids(zero, quat)
            self._fresh |= zero
        return np.stack(m, axis=-1)
