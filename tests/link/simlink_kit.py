"""Helpers the link tests share: connect with real cflib, stream logs, wait on onboard time.

Flights run in real time, so waits have generous wall-clock margins while the assertions are
made on the drone's own (onboard millisecond) timestamps.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

STATE_VARS = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "motor.m1", "motor.m2",
              "motor.m3", "motor.m4")
TARGET_VARS = ("ctrltarget.z", "ctrltarget.vz", "ctrltarget.mode_z", "motion.std")
"""What the drone is commanded to do: to read on its clock when it took a command."""


def connect(uri: str, cache: Path | None = None,
            timeout: float = 30.0) -> tuple[SyncCrazyflie, float]:
    """An open ``SyncCrazyflie`` and the seconds ``open_link`` took.

    ``open_link`` has no timeout of its own; a connection that does not come up within
    ``timeout`` s fails the test with cflib's connection state instead of hanging it.
    """
    scf = SyncCrazyflie(uri, cf=Crazyflie(rw_cache=str(cache) if cache else None))
    done = threading.Event()
    errors: list[BaseException] = []

    def run() -> None:
        try:
            scf.open_link()
        except Exception as exc:  # re-raised in the test's thread
            errors.append(exc)
        finally:
            done.set()

    t0 = time.monotonic()
    threading.Thread(target=run, name="test-open-link", daemon=True).start()
    if not done.wait(timeout):
        scf.cf.close_link()
        raise AssertionError(f"open_link({uri}) did not return in {timeout:g} s "
                             f"(cflib state {scf.cf.state})")
    if errors:
        raise errors[0]
    return scf, time.monotonic() - t0


class LogStream:
    """A running log block whose samples (onboard ms, values, wall time) are kept."""

    def __init__(self, cf: Crazyflie, names: Sequence[str] = STATE_VARS, period_ms: int = 10,
                 fetch: dict[str, str] | None = None) -> None:
        self.samples: list[tuple[int, dict[str, Any], float]] = []
        self._cv = threading.Condition()
        self.conf = LogConfig(name=f"test{id(self) % 1000}", period_in_ms=period_ms)
        for n in names:
            self.conf.add_variable(n, (fetch or {}).get(n))
        self.conf.data_received_cb.add_callback(self._on_data)
        cf.log.add_config(self.conf)
        self.conf.start()

    def _on_data(self, ts: int, data: dict[str, Any], conf: LogConfig) -> None:
        with self._cv:
            self.samples.append((ts, data, time.monotonic()))
            self._cv.notify_all()

    def stop(self) -> None:
        self.conf.stop()

    @property
    def now_ms(self) -> int:
        """Onboard time of the latest sample."""
        return self.samples[-1][0]

    def wait_for(self, cond: Callable[[dict[str, Any]], bool], timeout: float,
                 after_ms: int = 0) -> tuple[int, dict[str, Any]] | None:
        """The first sample after onboard ``after_ms`` meeting ``cond`` (wall ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cv:
            while True:
                for ts, d, _ in self.samples[seen:]:
                    if ts > after_ms and cond(d):
                        return ts, d
                seen = len(self.samples)
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cv.wait(left)

    def wait_ms(self, ms: int, timeout: float | None = None) -> None:
        """Wait until ``ms`` of onboard time have passed."""
        start = self.now_ms
        self.wait_for(lambda d: True, timeout or ms / 1000 * 3 + 2, after_ms=start + ms)

    def between(self, start_ms: int, end_ms: int) -> list[tuple[int, dict[str, Any]]]:
        return [(ts, d) for ts, d, _ in self.samples if start_ms <= ts <= end_ms]


def motors_off(d: dict[str, Any]) -> bool:
    return all(d[f"motor.m{i}"] == 0 for i in range(1, 5))


def supervisor_bits(cf: Crazyflie) -> int:
    """The supervisor bitfield, asked afresh (cflib caches it for 0.1 s)."""
    time.sleep(0.15)
    return cf.supervisor.read_bitfield()


def wait_can_fly(cf: Crazyflie, timeout: float = 5.0) -> None:
    """Wait until the supervisor allows flight (a freshly booted drone takes a moment)."""
    deadline = time.monotonic() + timeout
    while not supervisor_bits(cf) & (1 << 3):
        assert time.monotonic() < deadline, "the drone never became ready to fly"


# -- scenarios both transports run ------------------------------------------------------------

def check_toc(scf: SyncCrazyflie) -> None:
    """The TOCs carry the firmware's groups, cfrl's and the simulation's."""
    ptoc, ltoc = scf.cf.param.toc.toc, scf.cf.log.toc.toc
    assert "ctrlMel" in ptoc and len(ptoc["ctrlMel"]) == 19
    assert {"kp_xy", "kR_z", "massThrust"} <= set(ptoc["ctrlMel"])
    assert {"controller", "estimator"} <= set(ptoc["stabilizer"])
    assert {"x", "y", "z"} <= set(ltoc["stateEstimate"]) and {"x", "y", "z"} <= set(ltoc["simTruth"])
    assert ptoc["ctrlMel"]["kp_xy"].is_persistent()


def check_set_value(scf: SyncCrazyflie, name: str, value: float) -> None:
    """``set_value`` is echoed into cflib's cache and a fresh read gives it back."""
    cf = scf.cf
    scf.wait_for_params()
    group, short = name.split(".")
    got = threading.Event()
    cf.param.add_update_callback(group=group, name=short, cb=lambda n, v: got.set())
    cf.param.set_value(name, value)
    assert got.wait(5.0)
    assert float(cf.param.get_value(name)) == _f32(value)
    got.clear()
    cf.param.request_param_update(name)  # a read from the drone, not the echo
    assert got.wait(5.0)
    assert float(cf.param.get_value(name)) == _f32(value)


def _f32(x: float) -> float:
    import struct

    return struct.unpack("<f", struct.pack("<f", x))[0]


def check_log_rate(scf: SyncCrazyflie) -> None:
    """A 100 Hz block delivers ≥ 95 packets per second of the drone's clock, timestamps
    increasing, for 3 s of it."""
    log = LogStream(scf.cf, ("stateEstimate.x", "stateEstimate.z", "pm.vbat", "pm.state"),
                    fetch={"pm.vbat": "FP16"})
    assert log.wait_for(lambda d: True, timeout=5.0) is not None
    first = log.now_ms
    log.wait_ms(3000, timeout=20.0)
    log.stop()
    # a host too starved to run the drone's clock 3 s in 20 s is not a short window of logs
    assert log.now_ms >= first + 3000, f"the drone's clock ran {log.now_ms - first} ms in 20 s"
    window = log.between(first, first + 3000)
    stamps = [ts for ts, _ in log.between(0, 1 << 24)]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    # counted on the drone's clock (its timestamps), not the host's: how fast a busy host
    # delivers them is a bench figure (bench/link_loop.py)
    assert len(window) >= 3 * 95
    assert 3.3 < window[-1][1]["pm.vbat"] < 4.25 and window[-1][1]["pm.state"] == 0


def check_takeoff_and_land(scf: SyncCrazyflie) -> None:
    """``takeoff(0.5, 2.0)`` puts z at 0.5 ± 0.05 m within 3 s; ``land`` brings it down.

    Times are measured from when the drone took each command (its setpoint log), so a busy
    host delaying the command does not count against the drone.
    """
    cf = scf.cf
    log, tgt = LogStream(cf), LogStream(cf, TARGET_VARS)
    log.wait_for(lambda d: True, timeout=5.0)
    tgt.wait_for(lambda d: True, timeout=5.0)
    wait_can_fly(cf)
    # a drone that saw streamed setpoints (cflib's close_link sends one) keeps their priority
    cf.commander.send_notify_setpoint_stop()
    before = tgt.now_ms
    cf.high_level_commander.takeoff(0.5, 2.0)
    took = tgt.wait_for(lambda d: d["ctrltarget.mode_z"] == 1, timeout=10.0, after_ms=before)
    assert took is not None, "the take-off was not taken"
    t0 = took[0]
    log.wait_for(lambda d: True, timeout=15.0, after_ms=t0 + 3500)
    at3 = log.between(t0 + 3000, t0 + 3500)
    assert at3 and all(abs(d["stateEstimate.z"] - 0.5) <= 0.05 for _, d in at3)
    assert not motors_off(at3[-1][1])
    # a smooth 2 s rise, not a jump: half height is passed well after the command
    half = next(ts for ts, d in log.between(t0, t0 + 3500) if d["stateEstimate.z"] > 0.25)
    assert 600 <= half - t0 <= 2000
    before = tgt.now_ms
    cf.high_level_commander.land(0.0, 2.0)
    going = tgt.wait_for(lambda d: d["ctrltarget.vz"] < -0.01, timeout=10.0, after_ms=before)
    assert going is not None, "the landing was not taken"
    down = log.wait_for(lambda d: d["stateEstimate.z"] < 0.05, timeout=15.0, after_ms=going[0])
    assert down is not None and down[0] - going[0] <= 2600
    off = log.wait_for(motors_off, timeout=10.0, after_ms=down[0])
    assert off is not None and off[0] - going[0] <= 3000  # the landing move ends stopped
    cf.high_level_commander.stop()
    log.stop()
    tgt.stop()


def stream_onboard(send: Callable[[], None], log: LogStream, ms: int,
                   rate_hz: float = 50.0) -> None:
    """Call ``send`` at ``rate_hz`` until ``ms`` of onboard time have passed."""
    start = log.now_ms
    deadline = time.monotonic() + ms / 1000.0 * 3 + 5.0  # generous: a loaded host
    while log.now_ms < start + ms:
        assert time.monotonic() < deadline, "the drone's clock stalled"
        send()
        time.sleep(1.0 / rate_hz)


def check_position_setpoints(scf: SyncCrazyflie) -> None:
    """Streamed position setpoints move the drone; notify-stop hands over to a landing."""
    cf = scf.cf
    log = LogStream(cf)
    log.wait_for(lambda d: True, timeout=5.0)
    wait_can_fly(cf)
    stream_onboard(lambda: cf.commander.send_position_setpoint(0.0, 0.0, 0.4, 0.0), log, 2000)
    stream_onboard(lambda: cf.commander.send_position_setpoint(0.3, -0.2, 0.6, 0.0), log, 3000)
    _, d = log.samples[-1][:2]
    assert abs(d["stateEstimate.x"] - 0.3) < 0.05 and abs(d["stateEstimate.y"] + 0.2) < 0.05
    assert abs(d["stateEstimate.z"] - 0.6) < 0.05
    cf.commander.send_notify_setpoint_stop()
    cf.high_level_commander.land(0.0, 2.0)
    t = log.now_ms
    assert log.wait_for(motors_off, timeout=15.0, after_ms=t) is not None
    cf.high_level_commander.stop()
    log.stop()


def check_watchdog(scf: SyncCrazyflie) -> None:
    """Setpoints stop: level out after 500 ms, motors off 2 s after (then locked).

    The last setpoint carries a distinct z, so its onboard arrival is read from the drone's
    own setpoint log (the level-out keeps z).
    """
    cf = scf.cf
    log, tgt = LogStream(cf), LogStream(cf, TARGET_VARS)
    log.wait_for(lambda d: True, timeout=5.0)
    tgt.wait_for(lambda d: True, timeout=5.0)
    wait_can_fly(cf)
    stream_onboard(lambda: cf.commander.send_position_setpoint(0.0, 0.0, 0.5, 0.0), log, 2500)
    before = tgt.now_ms
    cf.commander.send_position_setpoint(0.0, 0.0, 0.55, 0.0)  # the last one
    last = tgt.wait_for(lambda d: abs(d["ctrltarget.z"] - 0.55) < 1e-4, timeout=5.0,
                        after_ms=before)
    assert last is not None
    off = log.wait_for(motors_off, timeout=10.0, after_ms=last[0])
    assert off is not None
    spinning = log.between(last[0] + 100, last[0] + 1900)
    assert spinning and not any(motors_off(d) for _, d in spinning)
    # the supervisor checks at 25 Hz and both logs sample every 10 ms
    assert 1990 < off[0] - last[0] < 2050
    # the free-fall exception locks it at the supervisor's next 25 Hz update: asked once the
    # drone's own clock is 100 ms (two updates) past the stop, however slow the host was
    assert log.wait_for(lambda d: True, timeout=10.0, after_ms=off[0] + 100) is not None
    assert supervisor_bits(cf) & (1 << 6)  # locked: a reboot is required
    log.stop()
    tgt.stop()


def check_emergency_stop(scf: SyncCrazyflie, raw_localization: bool = False) -> None:
    """An emergency stop in flight cuts the motors at once and locks the drone.

    Right before the stop a raw parameter write (``motion.flowStdFixed``, mirrored by the log
    variable ``motion.std``) marks on the drone's clock when the stop arrived.
    """
    from cflib.crtp.crtpstack import CRTPPacket

    cf = scf.cf
    log, tgt = LogStream(cf), LogStream(cf, TARGET_VARS)
    log.wait_for(lambda d: True, timeout=5.0)
    tgt.wait_for(lambda d: True, timeout=5.0)
    wait_can_fly(cf)
    cf.commander.send_notify_setpoint_stop()
    cf.high_level_commander.takeoff(0.4, 1.0)
    log.wait_ms(1500, timeout=10.0)
    assert not motors_off(log.samples[-1][1])
    ident = cf.param.toc.get_element_id("motion.flowStdFixed")
    cf.send_packet(CRTPPacket(0x22, struct.pack("<Hf", ident, 2.5)))
    if raw_localization:
        cf.send_packet(CRTPPacket(0x61, [3]))  # localization port, generic channel: stop
    else:
        cf.supervisor.send_emergency_stop()
    mark = tgt.wait_for(lambda d: d["motion.std"] == 2.5, timeout=5.0)
    assert mark is not None
    off = log.wait_for(motors_off, timeout=5.0, after_ms=mark[0] - 20)
    # motors off at the supervisor's next 25 Hz update, seen at the next 10 ms log sample
    assert off is not None and off[0] - mark[0] <= 50
    # locked by then, or at the next update: asked once the drone's clock is 100 ms on
    assert log.wait_for(lambda d: True, timeout=10.0, after_ms=off[0] + 100) is not None
    assert supervisor_bits(cf) & (1 << 6)
    cf.high_level_commander.takeoff(0.4, 1.0)  # refused: locked
    log.wait_ms(500, timeout=5.0)
    assert motors_off(log.samples[-1][1])
    log.stop()
    tgt.stop()
