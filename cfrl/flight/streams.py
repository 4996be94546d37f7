"""The drone's telemetry over cflib log blocks: state estimate, attitude and gyro, battery,
estimator variances and (on the simulator) ground truth.

Every packet is converted to SI at this boundary, kept for the flight's metrics and the
policy loop, and handed to the flight recorder (raw block and typed record).  cflib calls
the data callbacks from its own thread; everything here is guarded by one lock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from cflib.crazyflie.log import LogConfig

from cfrl.errors import CfrlError, ConfigError, LinkError
from cfrl.flight import units
from cfrl.flight.connection import Drone

STATE_VARS = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z",
              "stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz")
ATTITUDE_VARS = ("stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw",
                 "gyro.x", "gyro.y", "gyro.z")
BATTERY_VARS = ("pm.vbat", "pm.state")
KALMAN_VARS = ("kalman.varPX", "kalman.varPY", "kalman.varPZ")
TRUTH_VARS = ("simTruth.x", "simTruth.y", "simTruth.z")
TARGET_VARS = ("ctrltarget.x", "ctrltarget.y", "ctrltarget.z")

PM_LOW_POWER = 3
PM_SHUTDOWN = 4


@dataclass
class Series:
    """Samples of one quantity: host receive times s, onboard ms, values (N, k) in SI."""

    host_t: list[float] = field(default_factory=list)
    onboard_ms: list[int] = field(default_factory=list)
    values: list[np.ndarray] = field(default_factory=list)

    def append(self, host_t: float, onboard_ms: int, value: np.ndarray) -> None:
        self.host_t.append(host_t)
        self.onboard_ms.append(onboard_ms)
        self.values.append(value)

    def arrays(self, since: float = -np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(host_t, onboard_ms, values) of the samples received at or after ``since``."""
        t = np.asarray(self.host_t, dtype=float)
        k = t >= since
        vals = np.asarray(self.values, dtype=float)
        ob = np.asarray(self.onboard_ms, dtype=float)
        if not len(t):
            return t, ob, vals.reshape(0, 0)
        return t[k], ob[k], vals[k]


@dataclass(frozen=True)
class StateSample:
    """The latest full state: pos m, vel m/s (world), rpy rad (right-handed), gyro rad/s."""

    host_t: float
    onboard_ms: int
    pos: np.ndarray
    vel: np.ndarray
    rpy: np.ndarray
    gyro: np.ndarray

    def state12(self) -> np.ndarray:
        """``[x, y, z, roll, pitch, yaw, vx, vy, vz, wx, wy, wz]`` in SI (the hover env's)."""
        return np.concatenate([self.pos, self.rpy, self.vel, self.gyro])


class DroneStreams:
    """Start the log blocks on ``drone`` and keep what they deliver.

    ``period_ms`` is the state and attitude blocks' period (10 ms = 100 Hz).  ``recorder``
    (a :class:`cfrl.telemetry.FlightRecorder` or None) receives every packet.  The battery
    block runs at 10 Hz; the ``simTruth`` block runs when the drone's log TOC has it.
    """

    def __init__(self, drone: Drone, recorder=None, period_ms: int = 10,
                 clock: Callable[[], float] = time.time) -> None:
        self.drone = drone
        self.recorder = recorder
        self.period_ms = period_ms
        self._clock = clock
        self._lock = threading.Lock()
        self._configs: list[LogConfig] = []
        self.state = Series()
        self.attitude = Series()
        self.battery = Series()
        self.kalman = Series()
        self.truth = Series()
        self.target = Series()
        """The controller's position setpoint (``ctrltarget``, m), once :meth:`start_target` ran."""
        self._att: tuple[np.ndarray, np.ndarray] | None = None
        self._latest: StateSample | None = None
        self.last_rx = time.monotonic()
        self.errors: list[str] = []
        self.has_truth = all(self._in_toc(v) for v in TRUTH_VARS)
        self.record_errors = 0

    # -- setup -------------------------------------------------------------------------------

    def _in_toc(self, name: str) -> bool:
        return self.drone.cf.log.toc.get_element_by_complete_name(name) is not None

    def _add(self, name: str, variables: tuple[str, ...], period_ms: int,
             handler: Callable[[float, int, dict], None]) -> LogConfig:
        missing = [v for v in variables if not self._in_toc(v)]
        if missing:
            raise LinkError(f"the drone at {self.drone.uri} does not log {', '.join(missing)}")
        conf = LogConfig(name=name, period_in_ms=period_ms)
        for v in variables:
            conf.add_variable(v)

        def on_data(timestamp: int, data: dict, _conf: LogConfig) -> None:
            host_t = self._clock()
            with self._lock:
                self.last_rx = time.monotonic()
                handler(host_t, int(timestamp), data)
                self._record_block(name, data, host_t, int(timestamp))

        def on_error(_conf: LogConfig, msg: str) -> None:
            self.errors.append(f"log block {name}: {msg}")

        conf.data_received_cb.add_callback(on_data)
        conf.error_cb.add_callback(on_error)
        try:
            self.drone.cf.log.add_config(conf)
        except (KeyError, AttributeError) as exc:
            raise LinkError(f"cannot set up log block {name}: {exc}") from exc
        conf.start()
        self._configs.append(conf)
        return conf

    def start(self, kalman: bool = False, timeout_s: float = 3.0) -> None:
        """Start the blocks and wait until state, attitude and battery have each delivered."""
        self._add("state", STATE_VARS, self.period_ms, self._on_state)
        self._add("attitude", ATTITUDE_VARS, self.period_ms, self._on_attitude)
        self._add("battery", BATTERY_VARS, 100, self._on_battery)
        if self.has_truth:
            self._add("truth", TRUTH_VARS, self.period_ms, self._on_truth)
        if kalman:
            self.start_kalman()
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if self.state.host_t and self.attitude.host_t and self.battery.host_t:
                    return
            self.drone.check_link()
            time.sleep(0.01)
        raise LinkError(f"no telemetry from {self.drone.uri} within {timeout_s:g} s of starting "
                        "the log blocks")

    def add_logged_block(self, name: str, variables: tuple[str, ...], period_ms: int) -> None:
        """An extra block (a cfclient log configuration) that is only recorded, raw, as
        ``/cf/log/<name>``; its names must not be one of cfrl's own blocks."""
        if any(c.name == name for c in self._configs) or name in ("state", "attitude", "battery",
                                                                   "truth", "kalman", "target"):
            raise ConfigError(f"log block name {name!r} is already used by cfrl; rename it")
        self._add(name, variables, period_ms, lambda host_t, ms, data: None)

    def start_target(self) -> bool:
        """Start logging the controller's position setpoint (``ctrltarget``) at the state's rate:
        what the drone's own planner commands when it flies an uploaded trajectory.  False
        when the drone does not log it."""
        if any(c.name == "target" for c in self._configs):
            return True
        if not all(self._in_toc(v) for v in TARGET_VARS):
            return False
        self._add("target", TARGET_VARS, self.period_ms, self._on_target)
        return True

    def start_kalman(self, period_ms: int = 50) -> None:
        """Start the estimator-variance block (preflight's convergence check)."""
        if not any(c.name == "kalman" for c in self._configs):
            self._add("kalman", KALMAN_VARS, period_ms, self._on_kalman)

    def stop(self) -> None:
        """Stop and delete the blocks (best effort: the link may already be gone)."""
        for conf in self._configs:
            try:
                conf.stop()
                conf.delete()
            except Exception:  # noqa: BLE001 - a dead link must not mask the real outcome
                pass
        self._configs.clear()

    # -- handlers (under the lock) -----------------------------------------------------------

    def _record_block(self, name: str, data: dict, host_t: float, onboard_ms: int) -> None:
        if self.recorder is None:
            return
        try:
            self.recorder.log_block(name, data, host_t=host_t, onboard_ms=onboard_ms)
        except CfrlError:
            # A full disk must not stop a flight; the count shows up in the summary.
            self.record_errors += 1

    def _on_state(self, host_t: float, ms: int, d: dict) -> None:
        pos = np.array([d["stateEstimate.x"], d["stateEstimate.y"], d["stateEstimate.z"]], float)
        vel = np.array([d["stateEstimate.vx"], d["stateEstimate.vy"], d["stateEstimate.vz"]], float)
        self.state.append(host_t, ms, np.concatenate([pos, vel]))
        if self._att is None:
            return
        rpy, gyro = self._att
        self._latest = StateSample(host_t, ms, pos, vel, rpy, gyro)
        if self.recorder is not None:
            try:
                self.recorder.state(pos, vel, rpy, host_t=host_t, onboard_ms=ms)
            except CfrlError:
                self.record_errors += 1

    def _on_attitude(self, host_t: float, ms: int, d: dict) -> None:
        rpy = units.attitude_from_firmware(d["stateEstimate.roll"], d["stateEstimate.pitch"],
                                           d["stateEstimate.yaw"])
        gyro = units.rates_from_firmware(d["gyro.x"], d["gyro.y"], d["gyro.z"])
        self._att = (rpy, gyro)
        self.attitude.append(host_t, ms, np.concatenate([rpy, gyro]))
        if self.recorder is not None:
            try:
                self.recorder.gyro(gyro, host_t=host_t, onboard_ms=ms)
            except CfrlError:
                self.record_errors += 1

    def _on_battery(self, host_t: float, ms: int, d: dict) -> None:
        self.battery.append(host_t, ms, np.array([d["pm.vbat"], d["pm.state"]], float))
        if self.recorder is not None:
            try:
                self.recorder.battery(float(d["pm.vbat"]), state=int(d["pm.state"]), host_t=host_t,
                                      onboard_ms=ms)
            except CfrlError:
                self.record_errors += 1

    def _on_kalman(self, host_t: float, ms: int, d: dict) -> None:
        self.kalman.append(host_t, ms, np.array([d[v] for v in KALMAN_VARS], float))

    def _on_truth(self, host_t: float, ms: int, d: dict) -> None:
        self.truth.append(host_t, ms, np.array([d[v] for v in TRUTH_VARS], float))

    def _on_target(self, host_t: float, ms: int, d: dict) -> None:
        self.target.append(host_t, ms, np.array([d[v] for v in TARGET_VARS], float))

    # -- queries -----------------------------------------------------------------------------

    def latest(self) -> StateSample | None:
        """The newest full state, None before the first one."""
        with self._lock:
            return self._latest

    def age_s(self) -> float:
        """Seconds since the last telemetry packet of any block."""
        with self._lock:
            return time.monotonic() - self.last_rx

    def battery_v(self, window_s: float = 1.0) -> tuple[float, int] | None:
        """Mean battery voltage V over the last ``window_s`` and the latest ``pm.state``."""
        with self._lock:
            if not self.battery.host_t:
                return None
            t, _, v = self.battery.arrays(self.battery.host_t[-1] - window_s)
        return float(np.mean(v[:, 0])), int(v[-1, 1])

    def kalman_spread(self, n: int = 10) -> np.ndarray | None:
        """max − min of each position variance over the last ``n`` samples; None if fewer."""
        with self._lock:
            if len(self.kalman.values) < n:
                return None
            last = np.asarray(self.kalman.values[-n:], dtype=float)
        return last.max(axis=0) - last.min(axis=0)

    def clear_kalman(self) -> None:
        """Forget the variance samples (after an estimator reset)."""
        with self._lock:
            self.kalman = Series()

    def snapshot(self, which: str, since: float = -np.inf) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(host_t, onboard_ms, values) of ``state``, ``attitude``, ``truth`` … since a time."""
        with self._lock:
            return getattr(self, which).arrays(since)
