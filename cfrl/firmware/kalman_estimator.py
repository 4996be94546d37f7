"""The simulated drone's estimator: the firmware's Kalman filter fed by simulated sensors, or
the noise model (:mod:`cfrl.firmware.estimator`) as the fast option.

:class:`FirmwareEstimator` is what :class:`~cfrl.firmware.firmware.Firmware` ticks at 1 kHz.
``stabilizer.estimator`` picks the implementation as the firmware does at every tick
(``stabilizer.c``): 2 the Kalman filter (the firmware's choice with a positioning deck),
1 the noise model in place of the complementary filter, 0 the deck's default.  With
``sim://?estimator=noise`` the noise model serves every value (the fast option).

The Kalman path is ``estimator_kalman.c``'s task: every tick an accelerometer (g) and gyro
(deg/s) sample — the noise model's IMU readings plus a residual bias drawn at power-on
(σ 0.05 °/s, 2 mg: what is left after the firmware's at-rest calibration) — is averaged,
a prediction runs every 10 ms from the means (m/s², rad/s), process noise every tick, then
the measurements that arrived, finalisation, the state-bounds supervisor (reset outside
±``kalman.maxPos`` m, ±``kalman.maxVel`` m/s) and the externalised state.  The stabilizer
reads the state the task made one tick before, as ``estimatorKalman()`` copies it before it
wakes the task.  Measurements (:class:`MeasurementConfig`): the Lighthouse deck's crossing
beam position (σ 0.01 m in the filter, as ``lighthouse_position_est.c``) at ``lh_rate_hz``
after ``lh_delay_ms``; the Flow deck's counts every 10 ms (from the true body velocity over
the height and the body rates, the model ``mm_flow.c`` assumes, with ``flow_noise_counts``
of noise, rounded to counts, dropped at 100 counts or more as the deck driver does; below
0.1 m at that height, the filter's own floor) and its ToF range every 25 ms (below 5 m, the σ of
``zranger2.c``); external positions and poses sent over CRTP, with ``locSrv.extPosStdDev``
and ``extQuatStdDev``.  Units: SI inside; the firmware's g and deg/s for the IMU.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cfrl.firmware.estimator import DeckEstimator, Estimate, Sensors
from cfrl.firmware.kalman_core import KalmanCore, KalmanParams, SubSampler, within_bounds
from cfrl.firmware.kalman_mm import (
    FlowLog,
    FlowMeasurement,
    update_with_flow,
    update_with_pose,
    update_with_position,
    update_with_tof,
)

DEG_TO_RAD_F32 = np.float32(3.14159265358979) / np.float32(180.0)
PARAM_FIELDS = {
    "pNAcc_xy": "proc_noise_acc_xy", "pNAcc_z": "proc_noise_acc_z", "pNVel": "proc_noise_vel",
    "pNPos": "proc_noise_pos", "pNAtt": "proc_noise_att", "mNBaro": "meas_noise_baro",
    "mNGyro_rollpitch": "meas_noise_gyro_rollpitch", "mNGyro_yaw": "meas_noise_gyro_yaw",
    "initialX": "initial_x", "initialY": "initial_y", "initialZ": "initial_z",
    "initialYaw": "initial_yaw", "dragB_x": "drag_b_x", "dragB_y": "drag_b_y",
    "dragB_z": "drag_b_z", "cop_x": "cop_x", "cop_y": "cop_y", "cop_z": "cop_z",
}
"""``kalman.*`` parameter → :class:`KalmanParams` field (``estimator_kalman.c`` binds them to
``coreParams`` directly: a write takes effect at the next call that reads it)."""
FLOW_K = 0.01 * 35.0 / 0.71674 * 10.0
"""Counts per (rad of flow) in one 10 ms frame: dt·Npix/θpix over ``FLOW_RESOLUTION``."""
FLOW_MIN_HEIGHT = 0.1
TOF_MAX_M = 5.0
_EXP_COEFF = math.log(0.2 / 0.0025) / (4.0 - 2.5)


@dataclass(frozen=True)
class MeasurementConfig:
    """What the simulated decks deliver to the Kalman filter (rates Hz, delays ms, noise)."""

    lh_rate_hz: float = 50.0
    lh_delay_ms: float = 10.0
    flow_noise_counts: float = 1.0
    gyro_bias_dps: float = 0.05
    acc_bias_g: float = 0.002


def tof_std(distance: float) -> float:
    """``zranger2.c``: the ToF std dev, m, 2.5 mm at 2.5 m rising to 0.2 m at 4 m."""
    return 0.0025 * (1.0 + math.exp(_EXP_COEFF * (distance - 2.5)))


class FirmwareEstimator:
    """The estimate and sensor readings the simulated firmware flies on (see the module)."""

    def __init__(self, deck: str, seed: int, floor_offset: float, implementation: str,
                 param: Callable[[str], float], is_flying: Callable[[], bool],
                 config: MeasurementConfig | None = None) -> None:
        self.noise = DeckEstimator(deck, seed, floor_offset)
        if implementation == "kalman":
            from cfrl.firmware import kalman_jit

            kalman_jit.warm_up()  # before the real-time loop runs, not in its first tick
        self.deck = deck
        self.implementation = implementation
        self.param = param
        """Reads a parameter by full name (the firmware's param table)."""
        self.is_flying = is_flying
        """``supervisorIsFlying()``: the prediction's flying branch."""
        self.config = config or MeasurementConfig()
        rng = np.random.default_rng(seed + 7)
        c = self.config
        self.gyro_bias = (rng.standard_normal(3) * c.gyro_bias_dps).tolist()
        self.acc_bias = (rng.standard_normal(3) * c.acc_bias_g).tolist()
        self._rng = rng
        self._flow_noise = rng.standard_normal(4096).tolist()
        self._flow_i = 0
        self.kalman_active = False
        self.core: KalmanCore | None = None
        self.params = KalmanParams()
        self.flow_log = FlowLog()
        self._est = Estimate()
        self._pending = Estimate()
        self._acc = SubSampler(np.float32(9.81))
        self._gyro = SubSampler(DEG_TO_RAD_F32)
        self._acc_latest = (0.0, 0.0, 1.0)
        self._gyro_latest = (0.0, 0.0, 0.0)
        self._next_prediction_ms = 0
        self._lh_queue: collections.deque[tuple[int, tuple[float, float, float]]] = collections.deque()
        self._ext: list[tuple[str, tuple[float, ...]]] = []
        self._rate_window_ms = 0
        self._counts = [0, 0, 0]  # updates, predictions, finalisations this second
        self.rates = (0.0, 0.0, 0.0)
        """``kalman.rtUpdate``, ``rtPred``, ``rtFinal``: events in the last whole second."""
        self.resets = 0
        """Times the state-bounds supervisor reset the filter."""
        self._t_ms = 0
        self._init_due = False
        self._max_pos = 100.0
        self._max_vel = 10.0
        self._ext_version = -1
        self._ext_state: tuple[list[float], list[float], list[float], list[float]] = \
            ([0.0] * 3, [0.0] * 3, [0.0] * 3, [0.0, 0.0, 0.0, 1.0])
        self._ext_r: list[list[float]] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        self._ext_var: tuple[list[float], list[float]] = ([0.0] * 3, [0.0] * 3)

    # -- what the firmware reads ---------------------------------------------------------
    @property
    def est(self) -> Estimate:
        return self._est if self.kalman_active else self.noise.est

    @property
    def sens(self) -> Sensors:
        return self.noise.sens

    def select(self, estimator_type: int) -> None:
        """``stabilizer.estimator``: 2 Kalman, 1 the noise model, 0 the deck's default (Kalman
        with a positioning deck); other values leave the choice as it is.  Switching to the
        Kalman filter initialises it (``estimatorKalmanInit``)."""
        if estimator_type == 0:
            estimator_type = 2 if self.deck != "none" else 1
        if estimator_type not in (1, 2):
            return
        want = estimator_type == 2 and self.implementation == "kalman"
        if want and not self.kalman_active:
            # at the next tick, on its clock (a drone rebooted after an assert is not at 0 ms)
            self._init_due = True
        self.kalman_active = want

    def _read_params(self) -> None:
        p = self.params
        for name, attr in PARAM_FIELDS.items():
            setattr(p, attr, float(self.param(f"kalman.{name}")))
        # the state-bounds supervisor's limits (read with the rest, every prediction)
        self._max_pos = float(self.param("kalman.maxPos"))
        self._max_vel = float(self.param("kalman.maxVel"))

    def _init_kalman(self, now_ms: int) -> None:
        self._read_params()
        # no deck of the simulation asks for the attitude reversion to be off
        self.params.attitude_reversion = 0.001
        self.core = KalmanCore(self.params, now_ms)
        self._acc = SubSampler(np.float32(9.81))
        self._gyro = SubSampler(DEG_TO_RAD_F32)
        self._next_prediction_ms = now_ms
        self._lh_queue.clear()
        self._ext.clear()
        self._externalize(self._pending)
        self._est, self._pending = self._pending, Estimate()

    def reset(self, t: float, initial_x: float, initial_y: float, initial_z: float) -> None:
        """``kalman.resetEstimation``: both the noise model and the filter restart at ``t``
        (s); the filter reads ``kalman.initialX/Y/Z/Yaw`` itself."""
        self.noise.reset(t, initial_x, initial_y, initial_z)
        if self.kalman_active:
            self._init_kalman(int(round(t * 1000)))

    def external_position(self, pos: list[float]) -> None:
        """An external position over CRTP (``locSrv.extPosStdDev``)."""
        if self.kalman_active:
            self._ext.append(("pos", tuple(pos)))

    def external_pose(self, pos: list[float], quat: list[float]) -> None:
        """An external pose over CRTP, quaternion x, y, z, w."""
        if self.kalman_active:
            self._ext.append(("pose", (*pos, *quat)))

    # -- the 1 kHz tick ------------------------------------------------------------------
    def update(self, t: float, dt: float, pos: list[float], vel: list[float],
               acc_world: list[float], quat: list[float], omega: list[float]) -> None:
        """Advance by one tick given the truth (as :meth:`DeckEstimator.update`)."""
        self._t_ms = now = int(round(t * 1000))
        self.noise.update(t, dt, pos, vel, acc_world, quat, omega)
        if not self.kalman_active:
            return  # the noise model as it always was (its IMU has no bias)
        if self._init_due:
            self._init_due = False
            self._init_kalman(now)
        s = self.noise.sens
        gb, ab = self.gyro_bias, self.acc_bias
        s.gyro = [s.gyro[0] + gb[0], s.gyro[1] + gb[1], s.gyro[2] + gb[2]]
        s.acc = [s.acc[0] + ab[0], s.acc[1] + ab[1], s.acc[2] + ab[2]]
        # estimatorKalman(): the stabilizer takes the state of the task's last run
        self._est, self._pending = self._pending, self._est
        self._task(now, pos, vel, quat, omega)

    def _task(self, now: int, pos: list[float], vel: list[float], quat: list[float],
              omega: list[float]) -> None:
        core = self.core
        assert core is not None
        s = self.noise.sens
        self._acc.add(*s.acc)
        self._gyro.add(*s.gyro)
        self._acc_latest = (s.acc[0], s.acc[1], s.acc[2])
        self._gyro_latest = (s.gyro[0], s.gyro[1], s.gyro[2])
        if now - self._rate_window_ms >= 1000:  # statsCnt: the events of the last second
            c = self._counts
            self.rates = (float(c[0]), float(c[1]), float(c[2]))
            self._counts = [0, 0, 0]
            self._rate_window_ms = now
        counts = self._counts
        if now >= self._next_prediction_ms:
            self._read_params()
            core.predict(self.params, self._acc.finalize(), self._gyro.finalize(), now,
                         self.is_flying())
            self._next_prediction_ms = now + 10
            counts[1] += 1
        core.add_process_noise(self.params, now)
        self._measure(now, pos, vel, quat, omega)
        if core.finalize():
            counts[2] += 1
        # the bounds and the externalised state only move when the state did (most ticks
        # add process noise and nothing else)
        if core.version != self._ext_version and not within_bounds(core, self._max_pos,
                                                                    self._max_vel):
            self.resets += 1
            self._init_kalman(now)
        self._externalize(self._pending)
        counts[0] += 1

    def _measure(self, now: int, pos: list[float], vel: list[float], quat: list[float],
                 omega: list[float]) -> None:
        core = self.core
        assert core is not None
        c = self.config
        s = self.noise.sens
        if self.deck == "lighthouse":
            period = max(int(round(1000.0 / c.lh_rate_hz)), 1)
            if now % period == 0:
                m = s.lighthouse_pos
                self._lh_queue.append((now + int(round(c.lh_delay_ms)), (m[0], m[1], m[2])))
            q = self._lh_queue
            while q and q[0][0] <= now:
                update_with_position(core, q.popleft()[1], 0.01)
        elif self.deck == "flow":
            if now % 10 == 0:
                self._flow(pos, vel, quat, omega)
            if now % 25 == 0 and s.zrange_mm < TOF_MAX_M * 1000.0:
                d = s.zrange_mm / 1000.0
                update_with_tof(core, d, tof_std(d))
        if self._ext:
            sp = float(self.param("locSrv.extPosStdDev"))
            sq = float(self.param("locSrv.extQuatStdDev"))
            for kind, v in self._ext:
                if kind == "pos":
                    update_with_position(core, v[:3], sp)  # type: ignore[arg-type]
                else:
                    update_with_pose(core, v[:3], v[3:7], sp, sq)  # type: ignore[arg-type]
            self._ext.clear()

    def _flow(self, pos: list[float], vel: list[float], quat: list[float],
              omega: list[float]) -> None:
        """One PMW3901 frame: counts from the truth (body velocity, tilt, height, rates)."""
        core = self.core
        assert core is not None
        # below the filter's 0.1 m floor the counts are computed at it, as the model does
        # (on the floor at rest they are noise around 0, which holds the velocity at 0)
        height = max(pos[2] - self.noise.floor_offset, FLOW_MIN_HEIGHT)
        x, y, z, w = quat
        r22 = 1.0 - 2.0 * (x * x + y * y)
        if r22 < 0.1:
            return
        # body velocity: Rᵀ v
        vbx = ((1 - 2 * (y * y + z * z)) * vel[0] + 2 * (x * y + w * z) * vel[1]
               + 2 * (x * z - w * y) * vel[2])
        vby = (2 * (x * y - w * z) * vel[0] + (1 - 2 * (x * x + z * z)) * vel[1]
               + 2 * (y * z + w * x) * vel[2])
        i = self._flow_i
        n = self._flow_noise
        self._flow_i = (i + 2) % (len(n) - 1)
        sd = self.config.flow_noise_counts
        cx = round(FLOW_K * (vbx * r22 / height - omega[1]) + sd * n[i])
        cy = round(FLOW_K * (vby * r22 / height + omega[0]) + sd * n[i + 1])
        if abs(cx) >= 100 or abs(cy) >= 100 or self.param("motion.disable"):
            return  # the deck driver's outlier limit; flow disabled by parameter
        std = float(self.param("motion.flowStdFixed"))
        deck_pos = (float(self.param("flowdeck.flowdeckPos_x")),
                    float(self.param("flowdeck.flowdeckPos_y")),
                    float(self.param("flowdeck.flowdeckPos_z")))
        update_with_flow(core, FlowMeasurement(float(cx), float(cy), std, std, 0.01),
                         self._gyro_latest, deck_pos, self.flow_log)

    def _externalize(self, out: Estimate) -> None:
        """``kalmanCoreExternalizeState`` into ``out`` (the acceleration from the latest
        sample every tick, the rest when the state changed)."""
        core = self.core
        assert core is not None
        if core.version != self._ext_version:
            self._ext_version = core.version
            self._ext_state = core.externalize(self._acc_latest)
            self._ext_r = core.R.tolist()
            # the variances as of the last state change (the kalman.var* logs read P itself)
            d = core.P.diagonal().tolist()
            self._ext_var = (d[0:3], d[3:6])
        pos, vel, _, quat = self._ext_state
        r = self._ext_r
        ax, ay, az = self._acc_latest
        out.pos, out.vel, out.quat = pos, vel, quat
        out.var_pos, out.var_vel = self._ext_var
        out.acc_g = [r[0][0] * ax + r[0][1] * ay + r[0][2] * az,
                     r[1][0] * ax + r[1][1] * ay + r[1][2] * az,
                     r[2][0] * ax + r[2][1] * ay + r[2][2] * az - 1.0]


Getter = Callable[[], float | int]


def kalman_log_getters(est: FirmwareEstimator, fallback: dict[str, Getter]) -> dict[str, Getter]:
    """The ``kalman`` log group read from the filter while it runs, from ``fallback`` (the
    noise model's stand-ins) otherwise: states, variances, quaternion (q0 = w), rates."""
    g: dict[str, Getter] = {}

    def pick(name: str, kalman: Callable[[], float]) -> None:
        old = fallback[name]
        g[name] = lambda: kalman() if est.kalman_active and est.core is not None else old()

    names = ("stateX", "stateY", "stateZ", "statePX", "statePY", "statePZ", "stateD0",
             "stateD1", "stateD2")
    for i, n in enumerate(names):
        pick(f"kalman.{n}", lambda i=i: float(est.core.S[i]))  # type: ignore[union-attr]
    for i, n in enumerate(("varX", "varY", "varZ", "varPX", "varPY", "varPZ", "varD0", "varD1",
                           "varD2")):
        pick(f"kalman.{n}", lambda i=i: float(est.core.P[i, i]))  # type: ignore[union-attr]
    for i in range(4):
        pick(f"kalman.q{i}", lambda i=i: float(est.core.q[i]))  # type: ignore[union-attr]
    for i, n in enumerate(("rtUpdate", "rtPred", "rtFinal")):
        pick(f"kalman.{n}", lambda i=i: est.rates[i])
    return g


__all__ = ["FirmwareEstimator", "MeasurementConfig", "kalman_log_getters", "tof_std"]
