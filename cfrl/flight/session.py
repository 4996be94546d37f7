"""One flight: take off with the high-level commander, stream setpoints, land — with the
safety monitor on every wait and a guaranteed landing (or motor stop) on the way out.

Leaving the ``with FlightSession(...)`` block by any exception, Ctrl-C included, runs the
response its type calls for, records it, and re-raises with the outcome in the message:

- :class:`~cfrl.flight.safety.TiltAbort`, a second Ctrl-C: motors off at once;
- :class:`~cfrl.errors.LinkError`: a best-effort land command (the link may be half alive),
  then nothing to wait for: the firmware's watchdog levels out and stops the drone;
- anything else (geofence, operator interrupt, a bug): land, watching the link and the tilt.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from types import TracebackType

import numpy as np

from cfrl.config import FlightLimits
from cfrl.errors import CfrlError, ConfigError, FlightError, LinkError
from cfrl.flight import units
from cfrl.flight.connection import Drone
from cfrl.flight.keeper import SetpointKeeper
from cfrl.flight.safety import InterruptGuard, OperatorInterrupt, SafetyMonitor, TiltAbort
from cfrl.flight.shaping import SetpointShaper
from cfrl.flight.streams import DroneStreams, StateSample

SETPOINT_MODES = ("shaped", "position", "full_state")

Progress = Callable[[str, float | None], None]
"""Called with a status line and the fraction done (None when unknown)."""

LANDED_Z_M = 0.05
"""Below this altitude estimate (m) and nearly still, the drone counts as landed."""
TAKEOFF_TOLERANCE_M = 0.07
"""Takeoff is complete when the altitude estimate is this close to the target, m."""
LAND_SPEED_M_S = 0.4
"""Descent speed of the landing manoeuvre, m/s."""


STILL_M_S = 0.05
"""Below this vertical speed (m/s) a drone that has not reached its take-off height has
stalled: it hovers where its thrust and its controller's error balance."""


def takeoff_diagnosis(state: StateSample | None, height: float) -> str:
    """What a take-off that did not reach ``height`` m measured, and its likely cause."""
    if state is None:
        return "no state estimate arrived from the drone"
    z, vz = float(state.pos[2]), float(state.vel[2])
    if not math.isfinite(z):
        return "the drone's altitude estimate is not a number"
    short = height - z
    if z < LANDED_Z_M:
        return (f"the drone stayed on the ground (estimate {z:.2f} m): its motors cannot lift it, or "
                "the controller's feed-forward is far too low for this drone (cfrl gains trim)")
    if abs(vz) < STILL_M_S and short > 0:
        return (f"hovered at {z:.2f} m, {100 * short:.0f} cm below the take-off height: the controller's "
                "feed-forward mass is too low for this drone (cfrl gains trim --model NAME writes one "
                "from a calibrated model)")
    if abs(vz) < STILL_M_S:
        return (f"hovered at {z:.2f} m, {-100 * short:.0f} cm above the take-off height: the controller's "
                "feed-forward is too high for this drone (cfrl gains trim)")
    return f"still moving at {z:.2f} m ({vz:+.2f} m/s): a slow or oscillating climb"


class FlightSession:
    """Fly ``drone`` with the high-level commander and streamed setpoints.

    ``setpoints`` picks how streamed references are sent (:data:`SETPOINT_MODES`):
    ``shaped`` position setpoints with the velocity/acceleration feed-forward folded in by
    ``shaper`` (:mod:`cfrl.flight.shaping`), ``position`` plain position setpoints (the
    drone lags a moving reference), ``full_state`` cflib's full-state setpoints (position,
    velocity, acceleration; firmware that decodes generic type 6).  ``rate_hz``: streamed
    setpoint rate.  ``recorder``: a :class:`cfrl.telemetry.FlightRecorder` or None.
    """

    def __init__(self, drone: Drone, streams: DroneStreams, limits: FlightLimits, *, recorder=None,
                 interrupt: InterruptGuard | None = None, progress: Progress | None = None,
                 rate_hz: float = 50.0, setpoints: str = "position",
                 shaper: SetpointShaper | None = None) -> None:
        if setpoints not in SETPOINT_MODES:
            raise ConfigError(f"setpoints must be one of {', '.join(SETPOINT_MODES)}, got {setpoints!r}")
        if setpoints == "shaped" and shaper is None:
            raise ConfigError("shaped setpoints need a SetpointShaper")
        self.drone = drone
        self.cf = drone.cf
        self.streams = streams
        self.limits = limits
        self.recorder = recorder
        self.progress = progress
        self.rate_hz = rate_hz
        self.setpoints = setpoints
        self.shaper = shaper
        self.monitor = SafetyMonitor(drone, streams, limits, interrupt)
        self.airborne = False
        self.streaming = False
        self.received: np.ndarray = np.zeros(3)
        """The position (m) the drone decodes from the last setpoint sent (see :meth:`send`)."""
        self.streamed: list[tuple[float, np.ndarray]] = []
        """(trajectory time s, position the drone decodes) of each setpoint of the last
        :meth:`stream`, in the order sent."""
        self._resend: Callable[[], None] | None = None
        self._keeper: SetpointKeeper | None = None
        self._sent = 0
        self._kept_total = 0
        self.armed_by_us = False
        self.outcome = ""
        self.ground_state = "the drone was on the ground"
        self.events: list[tuple[float, str, str]] = []

    # -- recording ---------------------------------------------------------------------------

    def event(self, phase: str, detail: str = "") -> None:
        """A flight-phase event, kept and recorded."""
        t = time.time()
        self.events.append((t, phase, detail))
        self.record("event", phase, detail, host_t=t)

    def record(self, method: str, *args, **kw) -> None:
        if self.recorder is None:
            return
        try:
            getattr(self.recorder, method)(*args, **kw)
        except CfrlError:
            # A recording failure must never stop a landing.
            self.streams.record_errors += 1

    def say(self, text: str, fraction: float | None = None) -> None:
        if self.progress is not None:
            self.progress(text, fraction)

    # -- waiting -----------------------------------------------------------------------------

    def wait_until(self, cond: Callable[[], bool], timeout_s: float, what: str,
                   full_checks: bool = True) -> None:
        """Poll ``cond`` at 100 Hz under the safety monitor; :class:`FlightError` on timeout.

        ``full_checks`` False (while landing) watches only the link and the tilt."""
        deadline = time.monotonic() + timeout_s
        while True:
            self.check(full_checks)
            if cond():
                return
            if time.monotonic() > deadline:
                raise FlightError(f"timed out after {timeout_s:g} s waiting for {what}")
            time.sleep(0.01)

    def check(self, full: bool = True) -> None:
        """The safety rules now: all of them, or (``full`` False, while landing) only the link
        and the tilt."""
        if full:
            self.monitor.check(self.airborne)
            return
        self.monitor.check_link()
        self.monitor.check_tilt()

    def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` under the safety monitor."""
        end = time.monotonic() + seconds
        self.wait_until(lambda: time.monotonic() >= end, seconds + 1.0, "a pause")

    def _z(self) -> float:
        s = self.streams.latest()
        return float("nan") if s is None else float(s.pos[2])

    # -- commands ----------------------------------------------------------------------------

    def arm(self) -> None:
        """Arm through the supervisor when the firmware can be and is not yet armed."""
        if self.drone.protocol_version < 12:
            return
        sup = self.cf.supervisor
        if sup.can_be_armed and not sup.is_armed:
            sup.send_arming_request(True)
            self.armed_by_us = True
            self.wait_until(lambda: bool(sup.is_armed), 2.0, "the supervisor to arm")

    def takeoff(self, height: float, duration_s: float) -> None:
        """High-level takeoff to ``height`` m over ``duration_s``; waits until there."""
        self.event("takeoff", f"to {height:.2f} m in {duration_s:.1f} s")
        self.say(f"taking off to {height:.2f} m")
        self.record("hl_command", "takeoff", {"height": height, "duration": duration_s, "yaw": 0.0})
        # A previous client's last streamed setpoint (cflib's close_link sends one) outranks the
        # high-level commander until it is released.
        self.cf.commander.send_notify_setpoint_stop()
        self.cf.high_level_commander.takeoff(height, duration_s, yaw=0.0)
        self.airborne = True
        t0 = time.monotonic()
        try:
            self.wait_until(lambda: time.monotonic() - t0 >= duration_s
                            and abs(self._z() - height) < TAKEOFF_TOLERANCE_M,
                            duration_s + 3.0, f"the takeoff to {height:.2f} m")
        except FlightError as exc:
            raise FlightError(f"{exc}: {takeoff_diagnosis(self.streams.latest(), height)}") from exc

    def go_to(self, pos: np.ndarray, duration_s: float, yaw: float = 0.0) -> None:
        """High-level go-to an absolute position (m) over ``duration_s``, then wait for it."""
        pos = np.asarray(pos, dtype=float)
        if self.streaming:
            self.handover()
        self.record("hl_command", "go_to", {"x": pos[0], "y": pos[1], "z": pos[2], "yaw": yaw,
                                          "duration": duration_s})
        self.cf.high_level_commander.go_to(float(pos[0]), float(pos[1]), float(pos[2]), yaw,
                                           duration_s)
        self.sleep(duration_s)

    def send(self, pos: np.ndarray, vel: np.ndarray | None = None, acc: np.ndarray | None = None,
             yaw: float = 0.0) -> float:
        """Stream one setpoint (SI: m, m/s, m/s², rad); return the host time it was sent."""
        self.unkeep()
        vel = np.zeros(3) if vel is None else vel
        acc = np.zeros(3) if acc is None else acc
        t = time.time()
        self._sent += 1
        if self.setpoints == "shaped":
            pos = self.shaper.shape(pos, vel, acc)  # type: ignore[union-attr]
        if self.setpoints == "full_state":
            q = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
            args = (list(pos), list(vel), list(acc), q, 0.0, 0.0, 0.0)
            kind, values = "full_state", {
                "x": pos[0], "y": pos[1], "z": pos[2], "vx": vel[0], "vy": vel[1], "vz": vel[2],
                "ax": acc[0], "ay": acc[1], "az": acc[2], "yaw": yaw}
            self.cf.commander.send_full_state_setpoint(*args)
            # cflib packs the position as int(x * 1000) mm (truncated), the firmware reads mm
            self.received = np.trunc(np.asarray(pos, dtype=float) * 1000.0) / 1000.0

            def resend() -> None:
                self.cf.commander.send_full_state_setpoint(*args)
        else:
            wire = (float(pos[0]), float(pos[1]), float(pos[2]), units.yaw_to_firmware(yaw))
            kind, values = "position", {"x": pos[0], "y": pos[1], "z": pos[2], "yaw": yaw}
            self.cf.commander.send_position_setpoint(*wire)
            self.received = np.asarray(pos, dtype=np.float32).astype(float)  # as packed: float32

            def resend() -> None:
                self.cf.commander.send_position_setpoint(*wire)
        self.record("setpoint", kind, values, host_t=t)

        def resend_recorded() -> None:
            resend()
            self.record("setpoint", kind, values, host_t=time.time())

        self._resend = resend_recorded
        self.streaming = True
        return t

    def stream(self, sample: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
               duration_s: float, label: str, record_reference: bool = True) -> float:
        """Stream ``sample(t)`` → (pos, vel, acc) at :attr:`rate_hz` for ``duration_s``.

        Returns the host time of t = 0.  Each setpoint's reference is recorded at the host time
        it was sent, and (t, what the drone decodes) kept in :attr:`streamed`.  The safety
        monitor runs before every setpoint."""
        period = 1.0 / self.rate_hz
        n = int(math.floor(duration_s * self.rate_hz + 1e-9)) + 1
        start_mono = time.monotonic()
        t_host0 = time.time()
        last_say = -1.0
        self.streamed = []
        tt_sent = 0.0
        for i in range(n):
            target = start_mono + i * period
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.check(True)
            # a setpoint sent a period or more late (a busy host) carries the reference of when
            # it is sent, not the stale one of its slot: the drone is never told to be where it
            # should have been; on time, the slot's own time (bit-identical runs)
            tt = i * period
            if time.monotonic() - target >= period:
                tt = min(time.monotonic() - start_mono, duration_s)
            # nor back in time: the slots a late one overtook carry its time, not their own
            tt = tt_sent = max(tt, tt_sent)
            pos, vel, acc = sample(tt)
            sent = self.send(pos, vel, acc)
            self.streamed.append((tt, self.received))
            if record_reference:
                self.record("reference", tt, pos, vel, host_t=sent)
            if tt - last_say >= 0.25:
                self.say(f"{label} {tt:4.1f}/{duration_s:g} s", tt / duration_s if duration_s else 1.0)
                last_say = tt
        self.keep()
        return t_host0

    def keep(self) -> None:
        """Hold the drone on its last streamed setpoint until the flight's next command
        (:mod:`cfrl.flight.keeper`): every streamed phase ends in it, so whatever the host
        does before the next one, the drone's watchdog is fed."""
        if not self.streaming or self._resend is None or self._keeper is not None:
            return
        self._keeper = SetpointKeeper(self._resend, self._keeper_lands)
        self._keeper.start()

    def unkeep(self) -> None:
        """Stop holding (before any other command goes to the drone)."""
        k, self._keeper = self._keeper, None
        if k is not None:
            k.stop()
            self._kept_total += k.sent

    def kept_so_far(self) -> int:
        """Setpoints the running keeper has resent since the last stream ended (counted before
        they were sent); 0 when none is holding."""
        k = self._keeper
        return k.sent if k is not None else 0

    def setpoints_sent(self) -> int:
        """Streamed setpoints sent so far in this session, the keeper's resends included (each
        counted before it goes out): the difference of two readings is how many went out
        between them."""
        k = self._keeper
        return self._sent + self._kept_total + (k.sent if k is not None else 0)

    def _keeper_lands(self) -> None:
        # the keeper's own thread: no recorder, no waits, only the commands a landing needs
        z = self._z()
        self.cf.commander.send_notify_setpoint_stop()
        self.cf.high_level_commander.land(0.0, max(1.0, (z if math.isfinite(z) else 1.0) / LAND_SPEED_M_S),
                                          yaw=0.0)

    def handover(self) -> None:
        """Hand control back to the high-level commander after streamed setpoints."""
        self.unkeep()
        self.cf.commander.send_notify_setpoint_stop()
        self.streaming = False

    def land(self) -> None:
        """Land with the high-level commander, wait until down, then stop the motors."""
        self.event("landing")
        self.say("landing")
        if self.streaming:
            self.handover()
        z = self._z()
        duration = max(1.0, (z if math.isfinite(z) else 1.0) / LAND_SPEED_M_S)
        self.record("hl_command", "land", {"height": 0.0, "duration": duration, "yaw": 0.0})
        self.cf.high_level_commander.land(0.0, duration, yaw=0.0)

        def down() -> bool:
            s = self.streams.latest()
            return s is not None and s.pos[2] < LANDED_Z_M and abs(s.vel[2]) < 0.15

        try:
            self.wait_until(down, duration + 3.0, "the landing", full_checks=False)
        except BaseException:
            self._motors_off()
            self.airborne = False
            self.ground_state = "motors stopped after the landing failed"
            raise
        self._motors_off()
        self.airborne = False
        self.ground_state = "landed"
        self.event("landed")
        self.settle_on_ground()

    def settle_on_ground(self, timeout_s: float = 3.5) -> None:
        """Feed the setpoint watchdog with stop setpoints until the supervisor no longer counts
        the drone as flying (2 s after the motors stop).

        A drone that loses its setpoints while still "flying" trips the watchdog and locks
        until it is power-cycled; this matters whenever the drone outlives the connection (a
        real one, ``cfrl sim serve``).  Best effort: it never raises."""
        if self.drone.protocol_version < 12:
            return
        deadline = time.monotonic() + timeout_s
        try:
            while time.monotonic() < deadline and not self.drone.lost.is_set():
                self.cf.commander.send_stop_setpoint()
                if not self.cf.supervisor.is_flying:
                    return
                time.sleep(0.1)
        except Exception:  # noqa: BLE001 - the flight is over; a dying link must not mask its outcome
            return

    def _motors_off(self) -> None:
        self.unkeep()
        self.cf.high_level_commander.stop()
        self.cf.commander.send_stop_setpoint()
        self.record("hl_command", "stop", {})
        self.streaming = False

    def stop_motors(self, reason: str) -> None:
        """Motors off now (tilt, a second Ctrl-C)."""
        self._motors_off()
        self.airborne = False
        self.event("emergency_stop", reason)
        self.settle_on_ground()

    # -- the guaranteed exit -----------------------------------------------------------------

    def __enter__(self) -> FlightSession:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if exc is None:
            try:
                if self.airborne:
                    self.land()
            except BaseException as late:
                self._finish(late)
                raise  # _finish re-raises CfrlErrors with the outcome; others go on unchanged
            self._disarm()
            return False
        self._finish(exc)
        return False  # KeyboardInterrupt and bugs propagate unchanged, after the response

    def _finish(self, exc: BaseException) -> None:
        self.outcome = self._respond(exc)
        self._disarm()
        if isinstance(exc, CfrlError):
            raise type(exc)(f"{exc}; {self.outcome}") from exc

    def _respond(self, exc: BaseException) -> str:
        """Make the drone safe after ``exc``; return what was done, in words."""
        kind = "interrupted" if isinstance(exc, OperatorInterrupt) else "abort"
        if isinstance(exc, LinkError):
            self.event("link_lost", str(exc))
            if self.airborne:
                # Harmless if the link is dead; lands the drone if only telemetry died.
                try:
                    if self.streaming:
                        self.handover()
                    self.cf.high_level_commander.land(0.0, 2.0, yaw=0.0)
                except Exception:  # noqa: BLE001 - the link is gone; the watchdog takes over
                    pass
                return "sent a land command; the drone's watchdog stops it if that did not arrive"
            return self.ground_state
        self.event(kind, str(exc) or type(exc).__name__)
        if not self.airborne:
            return self.ground_state
        if isinstance(exc, TiltAbort | KeyboardInterrupt):
            self.stop_motors(str(exc) or "second interrupt")
            return "motors stopped"
        try:
            self.land()
            return "landed"
        except KeyboardInterrupt:
            self.stop_motors("second interrupt during landing")
            return "motors stopped (second interrupt during landing)"
        except TiltAbort as again:
            self.stop_motors(str(again))
            return f"motors stopped ({again})"
        except LinkError as again:
            self.event("link_lost", str(again))
            return f"landing interrupted: {again}"
        except CfrlError as again:
            self.stop_motors(str(again))
            return f"motors stopped after a failed landing ({again})"

    def _disarm(self) -> None:
        self.unkeep()
        if self.armed_by_us and not self.drone.lost.is_set():
            try:
                self.cf.supervisor.send_arming_request(False)
            except Exception:  # noqa: BLE001 - best effort after the flight
                pass
            self.armed_by_us = False
