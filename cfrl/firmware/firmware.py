"""The simulated STM32 firmware of one Crazyflie 2.1: bytes in, bytes out, a 1 kHz tick.

:meth:`Firmware.receive` takes one raw CRTP packet from a client (an opaque token saying who
sent it) and answers through the ``emit(raw, client)`` callback, as the firmware's tasks do;
:meth:`Firmware.tick` advances the firmware by one millisecond:

physics (every physics step) → sensors and deck estimator → high-level commander (100 Hz)
→ commander slot (priority rule) → supervisor (25 Hz: arming, watchdog, tumble) and its
setpoint override → controller on the *estimate* (:class:`~cfrl.control.stabilizer.Stabilizer`:
gyro filter, PID, Mellinger, Brescianini or Lee, power distribution) → motors → battery → due
log blocks.

Memories (CRTP port 4) are :mod:`cfrl.firmware.memories`: EEPROM, trajectory memory, deck
memories as a CF2.1 registers them.

Nothing here knows about time passing on its own: :class:`~cfrl.firmware.realtime.RealtimeLoop`
calls :meth:`advance` against the wall clock.  :meth:`receive`, :meth:`tick` and :meth:`advance`
are serialised by :attr:`lock` (for single-threaded use: tests, benches).  Links use
:meth:`post`, which never waits on the lock or on a tick: link-layer requests whose answers do
not depend on the firmware's state (ping, link source, platform versions, parameter and log
TOCs) are answered at once on the caller's thread; everything else is handled at once too
when no tick holds the lock (a non-blocking try), and otherwise queued for the firmware's
thread, which works the queue before each tick, as the firmware's CRTP tasks take packets
from their queues.  The queue is bounded (:data:`INBOX_MAX`, oldest dropped and
counted), so no burst of datagrams can hold up the link or the tick.

The firmware is three parts: the body under it (physics, effects, battery, truth:
:mod:`cfrl.firmware.body`), the CRTP ports and the packet intake (:mod:`cfrl.firmware.fw_ports`)
with which parameters act and how the controller is selected (:mod:`cfrl.firmware.fw_params`),
and here the boot and the tick.

A failed ``ASSERT`` (:mod:`cfrl.firmware.cfassert`: the carefree ``flightmode.yawMode`` 0 on a
legacy setpoint, ``system.doAssert``) does what ``assertFail`` does: motors stopped at once, the
packet's reply and every queued one lost, the STM32 silent for :data:`~cfrl.firmware.cfassert.REBOOT_MS`
(physics goes on: a flying drone falls), then an STM32 reset in place — parameters back to their
defaults plus the EEPROM, log blocks and trajectories forgotten, the onboard clock of the log
packets from 0 — that keeps the body, the battery, the EEPROM, the link's client and the assert
snapshot.  Its boot prints the assert on the console and fails the self test
(``system.selftestPassed`` 0): from then on the drone answers its link but its stabilizer,
estimator and supervisor never run and its motors stay off, until a power cycle
(:class:`~cfrl.firmware.board.SimCrazyflie`'s power switch or a new ``sim://`` connection).
"""

from __future__ import annotations

import collections
import logging
import math
import threading
from collections.abc import Callable
from typing import Any

import numpy as np

from cfrl.control.mellinger import ControlOutput
from cfrl.control.stabilizer import Stabilizer
from cfrl.firmware import crtp
from cfrl.firmware.battery import STATE_SHUTDOWN
from cfrl.firmware.body import Body
from cfrl.firmware.catalog import log_entries, param_specs
from cfrl.firmware.cfassert import (
    REBOOT_MS,
    AssertSnapshot,
    FirmwareAssert,
    boot_lines,
    fail_text,
    snapshot_text,
)
from cfrl.firmware.commander import (
    PRIORITY_HIGHLEVEL,
    Commander,
    FwSetpoint,
    LegacyDecoder,
    StabMode,
)
from cfrl.firmware.crtp import Packet
from cfrl.firmware.eeprom import Eeprom
from cfrl.firmware.estimate_track import load_track
from cfrl.firmware.fw_params import PID_AVAILABLE, ParamBindings
from cfrl.firmware.fw_ports import DEVICE_TYPE, FIRMWARE_VERSION, INBOX_MAX, PROTOCOL_VERSION, CrtpPorts
from cfrl.firmware.hlc import HighLevelCommander
from cfrl.firmware.kalman_estimator import FirmwareEstimator, MeasurementConfig
from cfrl.firmware.log_sources import log_getters
from cfrl.firmware.logs import LogService, LogTable
from cfrl.firmware.memories import build_memories
from cfrl.firmware.oot import OotController
from cfrl.firmware.options import SimOptions
from cfrl.firmware.params import ParamService, ParamTable
from cfrl.firmware.setpoints import CONTROLLER_SETPOINTS, STOP, level_out
from cfrl.firmware.supervisor import Supervisor
from cfrl.geometry import RAD2DEG, quat_mul, yaw_from_quat
from cfrl.sim.world import Member

LINK_TIMEOUT_MS = 1000
"""No packet for this long and the link counts as down (the radio link's activity timeout)."""

ERRORS_KEPT = 20
SETPOINT_JOURNAL_MAX = 30_000
"""Streamed setpoints kept in :attr:`Firmware.setpoint_journal` (10 min at 50 Hz)."""

Emit = Callable[[bytes, Any], None]
log = logging.getLogger("cfrl.sim")



class Firmware(Body, ParamBindings, CrtpPorts):
    """One powered-on simulated Crazyflie (see the module docstring)."""

    def __init__(self, options: SimOptions, emit: Emit, world_member: Member | None = None) -> None:
        self.options = options
        self.world_member = world_member
        """This drone's place in a shared world (:mod:`cfrl.sim.world`): told the truth
        position at every physics step; None when the drone flies alone."""
        self.emit = emit
        self.lock = threading.RLock()
        self.now_ms = 0
        self._init_body()
        self._est_track = load_track(self.options.estimate_error) if self.options.estimate_error else None
        self._est_track_t0: int | None = None
        """The tick the first position setpoint arrived at (the recorded error's time zero)."""
        self.eeprom = Eeprom(self.options.eeprom)
        self.last_client: Any = None
        self.rx_count = self.tx_count = 0
        self.rx_rate = self.tx_rate = 0
        self.console_lines: list[str] = []
        """Every console line the firmware printed (the last 200), sent or not."""
        self.errors: list[str] = []
        """The last unexpected errors met while handling packets or ticking (for diagnosis);
        each is also logged (``cfrl.sim``) and counted in :attr:`error_count`."""
        self.error_count = 0
        self.setpoints_refused = 0
        """Streamed setpoint packets dropped for a NaN or infinite value (see
        :mod:`cfrl.firmware.commander`): not errors of the firmware, the sender's."""
        self._inbox: collections.deque[tuple[Packet, Any]] = collections.deque()
        self.inbox_dropped = 0
        """Packets dropped because :data:`INBOX_MAX` were already waiting."""
        self.wake: Callable[[], None] | None = None
        """Called after :meth:`post` queues a packet (the realtime loop's wake-up)."""
        self.assert_snapshot: AssertSnapshot | None = None
        """The last failed assert (``cfassert.c``'s ``.nzds`` snapshot: kept by a reset, lost
        at power-off, as this object is)."""
        self.halted_until_ms: int | None = None
        """While set, the STM32 is resetting after a failed assert (until this ``now_ms``)."""
        self.boots_after_assert = 0
        self.oot = OotController(self, self.options.app) if self.options.app is not None else None
        """The out-of-tree controller app (``sim://?app=DIR``), or None: :mod:`cfrl.firmware.oot`."""
        self._boot(None)

    def _boot(self, snap: AssertSnapshot | None) -> None:
        """The STM32's RAM state at a boot: at power-on (``snap`` None) or at the reset after
        the failed assert ``snap`` (``cfAssertNormalStartTest`` then fails the self test)."""
        self.boot_ms = self.now_ms
        """``now_ms`` at this boot: the onboard clock of log packets counts from it."""
        self.started = snap is None
        """``systemStart()`` was called (the self test passed): the stabilizer loop runs."""
        self._snapshot_type = snap
        """``currentType`` of cfassert.c: what ``system.assertInfo`` prints."""
        self._dump_assert_info = False
        self.stabilizer = Stabilizer("mellinger")
        self.stabilizer.oot = self.oot
        o = self.options
        self.estimator = FirmwareEstimator(
            o.deck, o.seed, self.model.collision_half_height, o.estimator,
            lambda name: self.params[name], lambda: self.supervisor.is_flying,
            MeasurementConfig(lh_rate_hz=o.lh_rate, lh_delay_ms=o.lh_delay_ms))
        self.supervisor = Supervisor()
        self.commander = Commander()
        self.legacy = LegacyDecoder()
        self.hlc = HighLevelCommander()
        self.pwm = [0, 0, 0, 0]
        self.control = ControlOutput(0.0, 0.0, 0.0, 0.0)
        self.active_setpoint = FwSetpoint()
        self.setpoint_journal: collections.deque[tuple[int, tuple[float, ...]]] = \
            collections.deque(maxlen=SETPOINT_JOURNAL_MAX)
        """(onboard ms, position m) of every setpoint the CRTP commander accepted since this
        boot, in order: when the drone got what, on its own clock (a flight is judged against
        it, not the host's clock; a simulation aid, the STM32 keeps no such record)."""
        self.hl_journal: collections.deque[tuple[int, int, int]] = \
            collections.deque(maxlen=SETPOINT_JOURNAL_MAX)
        """(onboard ms, command byte, result errno) of every high-level command run since this
        boot, in order: the tick an uploaded trajectory started, on the drone's own clock (the
        same simulation aid)."""
        self.ext_pos = [0.0, 0.0, 0.0]
        self.ext_quat = [0.0, 0.0, 0.0, 1.0]
        self.last_rx_ms: int | None = None
        self._reset_pending = False
        self._acc_peak = 1.0
        self.controller_value = 0

        self.params = ParamTable(param_specs() + (self.oot.param_specs() if self.oot else []), self.eeprom)
        self.params.set_local("deck.bcFlow2", int(self.options.deck == "flow"))
        # flowdeck_v1v2.c initialises its VL53L1x through the Z-ranger v2 driver
        self.params.set_local("deck.bcZRanger2", int(self.options.deck == "flow"))
        self.params.set_local("deck.bcLighthouse4", int(self.options.deck == "lighthouse"))
        self.params.set_local("lighthouse.bsAvailable", 0x3 if self.options.deck == "lighthouse" else 0)
        # the firmware picks the Kalman estimator when a positioning deck is found
        self.params.set_local("stabilizer.estimator", 2 if self.options.deck != "none" else 1)
        self.params.load_eeprom()
        self.param_service = ParamService(self.params)
        self.memory = build_memories(self.options.deck, self.params.eeprom, self._param_ctype,
                                     self.hlc.traj_memory)
        if self.oot is not None:
            self.oot.boot()
        self._bind_params()
        # stabilizer.c switches the estimator when the parameter changes (and at power-on)
        self.params.on_write("stabilizer.estimator", lambda n, v: self.estimator.select(int(v)))
        self.estimator.select(int(self.params["stabilizer.estimator"]))
        app_logs, app_getters = self.oot.log_entries() if self.oot is not None else ([], {})
        self.logs = LogService(LogTable(log_entries() + app_logs, {**log_getters(self), **app_getters}))
        if snap is not None:
            self.boots_after_assert += 1
            # cfAssertNormalStartTest: the snapshot is reported and cleared, the self test fails
            self.assert_snapshot = None
            self.params.set_local("system.selftestPassed", 0)
            p = self.params
            for line in boot_lines(DEVICE_TYPE, FIRMWARE_VERSION,
                                   (int(p["cpu.id0"]), int(p["cpu.id1"]), int(p["cpu.id2"])),
                                   int(p["cpu.flash"]), snap):
                self.console(line)

    # -- console ---------------------------------------------------------------------------
    def console(self, text: str) -> None:
        """Print a line on the console port (CRTP port 0), as the firmware's DEBUG_PRINT."""
        line = text.rstrip("\n") + "\n"
        self.console_lines.append(line)
        del self.console_lines[:-200]
        if self.last_client is None:
            return
        data = line.encode("ascii", errors="replace")
        for i in range(0, len(data), crtp.MAX_DATA):
            self._send(Packet(crtp.PORT_CONSOLE, 0, data[i:i + crtp.MAX_DATA]), self.last_client)

    def _send(self, pk: Packet, client: Any) -> None:
        self.tx_count += 1
        self.emit(pk.to_bytes(), client)

    def record_error(self, text: str) -> None:
        """Keep (the last :data:`ERRORS_KEPT`), count and log an unexpected error."""
        self.error_count += 1
        self.errors.append(text)
        del self.errors[:-ERRORS_KEPT]
        # a held NaN setpoint fails every tick: log the first few and then every 1000th
        if self.error_count <= 5 or self.error_count % 1000 == 0:
            log.warning("simulated firmware (error %d): %s", self.error_count, text)

    # -- the 1 kHz loop --------------------------------------------------------------------
    def _yaw_deg(self) -> float:
        x, y, z, w = self.estimator.est.quat
        return yaw_from_quat(x, y, z, w) * RAD2DEG

    def tick(self) -> None:
        """Advance the firmware by one millisecond (queued packets first)."""
        with self.lock:
            self._work_inbox()
            self._tick()

    def advance(self, n: int) -> None:
        """Handle the queued packets, then run ``n`` ticks (0: only the packets)."""
        with self.lock:
            self._work_inbox()
            for _ in range(n):
                self._tick()

    def _assert_fail(self, exc: FirmwareAssert) -> None:
        """``assertFail``: snapshot stored, motors stopped, the STM32 reset (see the module)."""
        snap = AssertSnapshot(exc.file, exc.line)
        self.assert_snapshot = snap
        # DEBUG_PRINT puts it in the transmit queue; the reset comes before it is sent
        self.console_lines.append(fail_text(snap) + "\n")
        self.pwm = [0, 0, 0, 0]  # motorsStop()
        self._inbox.clear()
        self.halted_until_ms = self.now_ms + REBOOT_MS
        log.info("simulated firmware: %s, resetting", fail_text(snap))

    @property
    def uptime_ms(self) -> int:
        """The onboard clock (``xTaskGetTickCount``): ms since the last boot."""
        return self.now_ms - self.boot_ms

    def _tick(self) -> None:
        now = self.now_ms
        if now > 0 and now % self._ticks_per_physics == 0:
            self._step_physics()
        if self.halted_until_ms is not None:
            if now < self.halted_until_ms:
                # the STM32 in reset: motors off, the body and the battery go on
                if now % 10 == 0:
                    self.battery.step((0, 0, 0, 0), 0.01)
                self.now_ms = now + 1
                return
            snap = self.assert_snapshot
            self.halted_until_ms = None
            self._boot(snap)
        if not self.started:
            self._tick_not_started(now)
            return
        t = now / 1000.0
        est_mod = self.estimator
        if self._reset_pending:
            self._reset_pending = False
            p = self.params
            est_mod.reset(t, float(p["kalman.initialX"]), float(p["kalman.initialY"]),
                          float(p["kalman.initialZ"]))
            p.set_local("kalman.resetEstimation", 0)
        est_mod.update(t, 0.001, self.truth_pos, self.truth_vel, self.truth_acc,
                       self.truth_quat, self.truth_omega)
        est = est_mod.est
        sup = self.supervisor
        ax, ay, az = est_mod.sens.acc
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        if abs(norm - 1.0) > abs(self._acc_peak - 1.0):
            self._acc_peak = norm

        can_fly = sup.can_fly
        self.hlc.block(not can_fly)
        if can_fly and now % 10 == 0:
            hsp = self.hlc.setpoint(t, np.array(est.pos), np.array(est.vel),
                                    math.radians(self._yaw_deg()))
            if hsp is not None:
                self.commander.set(hsp, PRIORITY_HIGHLEVEL, now)
        sp = self.commander.setpoint
        # without flight clearance the firmware flies the zeroed setpoint (timestamp 0)
        age = self.commander.age_ms(now) if can_fly else now
        if not can_fly:
            sp = FwSetpoint()

        if now % 40 == 0:
            before = sup.state
            sup.update(now, (ax, ay, az), any(p > 0 for p in self.pwm), age,
                       self.hlc.active, self.hlc.planner.finished(t), self.hlc.planner.disabled,
                       peak_g=self._acc_peak)
            self._acc_peak = 1.0
            if sup.state != before:
                self._announce(sup.state.name)
        override = sup.override_mode()
        if override == "level":
            sp = level_out(sp)
        elif override == "stop" or self.battery.state == STATE_SHUTDOWN:
            sp = FwSetpoint()
        self.active_setpoint = sp

        csp = CONTROLLER_SETPOINTS[self.stabilizer.controller](sp, self._yaw_deg())
        pos_seen, vel_seen, quat_seen = est.pos, est.vel, est.quat
        if self._est_track is not None:
            pos_seen, vel_seen, quat_seen = self._with_recorded_error(now, sp, pos_seen, vel_seen,
                                                                      quat_seen)
        try:
            pwm = self.stabilizer.tick(csp, pos_seen, vel_seen, quat_seen, est_mod.sens.gyro)
        except (ValueError, OverflowError) as exc:
            # a non-finite setpoint or gain: the STM32 converts NaN to 0 where Python raises,
            # so the motors get 0 and the controller restarts clean
            self.record_error(f"controller: {type(exc).__name__}: {exc}")
            self.stabilizer.reset()
            pwm = (0.0, 0.0, 0.0, 0.0)
        self.control = self.stabilizer.last
        # the zero setpoint stops the in-tree controllers' motors; an out-of-tree one decides
        stop = csp is STOP and self.stabilizer.controller != "oot"
        if not sup.motors_allowed or self.battery.state == STATE_SHUTDOWN or stop:
            self.pwm = [0, 0, 0, 0]
        elif self.params["motorPowerSet.enable"]:
            self.pwm = [int(self.params[f"motorPowerSet.m{i}"]) for i in range(1, 5)]
        else:
            idle = int(self.params["powerDist.idleThrust"])
            self.pwm = [max(int(v), idle) for v in pwm]
        if now % 10 == 0:
            self.battery.step(tuple(self.pwm), 0.01)
        self._tick_services(now)

    def _with_recorded_error(self, now: int, sp: FwSetpoint, pos: list[float], vel: list[float],
                             quat: list[float]) -> tuple[list[float], list[float], list[float]]:
        """The estimate with the recorded error in force (none before the first position
        setpoint arrives; see :mod:`cfrl.firmware.estimate_track`)."""
        track = self._est_track
        assert track is not None
        if self._est_track_t0 is None:
            if sp.mode_x != StabMode.ABS:
                return pos, vel, quat
            self._est_track_t0 = now
        i = track.index((now - self._est_track_t0) / 1000.0)
        dp, dv = track.pos[i].tolist(), track.vel[i].tolist()
        seen = quat if track.att is None else quat_mul(track.att[i], quat).tolist()
        return ([p + d for p, d in zip(pos, dp, strict=True)],
                [v + d for v, d in zip(vel, dv, strict=True)], seen)

    def _tick_not_started(self, now: int) -> None:
        """A tick after a failed self test: no ``systemStart()``, so the stabilizer loop (and
        with it the estimator, the supervisor, the high-level commander) never runs and the
        motors stay off; the CRTP services (parameters, logs, console) still do."""
        self.pwm = [0, 0, 0, 0]
        if now % 10 == 0:
            self.battery.step((0, 0, 0, 0), 0.01)
        self._tick_services(now)

    def _tick_services(self, now: int) -> None:
        if now % 1000 == 0:
            self.rx_rate, self.tx_rate = self.rx_count, self.tx_count
            self.rx_count = self.tx_count = 0
        if self._dump_assert_info:
            # the idle hook: printAssertSnapshotData, dumpAssertInfo back to 0
            self._dump_assert_info = False
            self.params.set_local("system.assertInfo", 0)
            self.console(snapshot_text(self._snapshot_type))
        if self.logs.blocks and not self.link_connected:
            # as log.c: with the link down, logging stops and every block is forgotten
            self.logs.reset()
        for pk, client in self.logs.due(self.uptime_ms):
            self._send(pk, client)
        self.now_ms = now + 1

    @property
    def link_connected(self) -> bool:
        """Whether a packet arrived within the last second (``crtpIsConnected``)."""
        return self.last_rx_ms is not None and self.now_ms - self.last_rx_ms < LINK_TIMEOUT_MS

    def _announce(self, state: str) -> None:
        messages = {
            "EXCEPT_FREE_FALL": "SUP: free falling!",
            "LOCKED": "SUP: Locked, reboot required",
            "CRASHED": "SUP: Crashed, recovery required",
        }
        if state in messages:
            self.console(messages[state])

    def close(self, timeout: float = 1.0) -> bool:
        """Release the physics (pybullet client); False when a tick still held the lock after
        ``timeout`` s (the physics is then left to the process's exit)."""
        if self.world_member is not None:
            self.world_member.leave()  # the body is gone with the power
        if self.oot is not None:
            self.oot.close()
        if not self.lock.acquire(timeout=timeout):
            self.record_error("close: a tick still running; physics left open")
            return False
        try:
            self.physics.close()
        finally:
            self.lock.release()
        return True


__all__ = ["DEVICE_TYPE", "FIRMWARE_VERSION", "INBOX_MAX", "PID_AVAILABLE", "PROTOCOL_VERSION", "Firmware"]
