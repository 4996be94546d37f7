"""Replay a real flight's setpoints through the simulated Crazyflie, over cflib.

The drone receives the stream as a real one would: cflib Commander position setpoints
(x, y, z, yaw), sent at the recorded times (paced by the drone's own clock), then a stop setpoint
where the real motors stopped.  Before that the usual preparation: the controller is
selected by parameter (``stabilizer.controller`` 1 PID, 2 Mellinger with the gains pushed and
verified) and the estimator reset until it converges.  The default URI flies a Lighthouse
drone (``sim://?deck=lighthouse``): absolute positions with millimetre noise, the nearest of
the simulated decks to the motion capture the real flights had.

The simulated drone stands at its own origin; the setpoints are translated into its frame
(:func:`cfrl.sim.replay.sim_origin`) and what it flew is translated back, so its path
compares directly with the real one.  Its ground truth (``simTruth``) stands for the real
flight's motion capture, and is sampled at the times the setpoints of the real flight's
samples were sent.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.gains import MellingerGains
from cfrl.errors import ConfigError, FlightError, LinkError
from cfrl.flight import paramio, preflight
from cfrl.flight import params as fparams
from cfrl.flight.connection import Drone, connect
from cfrl.flight.session import FlightSession
from cfrl.flight.streams import DroneStreams
from cfrl.flight.units import ONBOARD_CLOCK_WRAP_MS, unwrap_onboard_ms
from cfrl.realdata.flight import RealFlight
from cfrl.sim.replay import TAIL_S, ReplayTrace, sim_origin

DEFAULT_URI = "sim://?deck=lighthouse"
PID = 1
EXTRAPOLATE_MS = 20.0
"""How far past its last telemetry packet the drone's clock is assumed to run, ms (packets
come every 10 ms)."""

Progress = Callable[[int, int], None]


@dataclass
class LinkReplay:
    """What the simulated drone did: the trace on the real flight's samples, and the raw
    telemetry counts and timing of the stream as sent."""

    trace: ReplayTrace
    uri: str
    connect_s: float
    converge_s: float
    setpoints_sent: int
    late_max_ms: float
    """Largest delay of a setpoint behind its recorded time on the drone's clock, ms."""
    late_median_ms: float
    """Median delay of the setpoints behind their recorded times on the drone's clock, ms."""
    sent_span_s: float
    """Drone time from the first setpoint sent to the last: the recorded span when on time."""
    host_span_s: float
    """The same on the host's clock: longer when the simulator ran slower than real time."""
    state_samples: int
    estimate_error_rms_m: float
    """RMS distance of the drone's own estimate from its ground truth, m."""


def _select(drone: Drone, controller: str, gains: MellingerGains, gains_id: str) -> None:
    if controller == "mellinger":
        fparams.push(drone, gains, gains_id)  # selects the Mellinger and verifies every gain
        return
    paramio.write(drone, fparams.CONTROLLER_PARAM, PID)
    now = int(paramio.read(drone, fparams.CONTROLLER_PARAM))
    if now != PID:
        raise FlightError(f"could not select the PID controller ({fparams.CONTROLLER_PARAM} reads {now})")


def _interp(t: np.ndarray, ts: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, ts, v[:, i]) for i in range(v.shape[1])], axis=1)


def _quat(rpy: np.ndarray) -> np.ndarray:
    cr, cp, cy = (np.cos(rpy[:, i] / 2) for i in range(3))
    sr, sp, sy = (np.sin(rpy[:, i] / 2) for i in range(3))
    return np.stack([sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy], axis=1)


class DroneClock:
    """The simulated drone's own clock, ms, read from its telemetry.

    The latest state packet's onboard stamp, advanced by the host clock since it arrived, but
    by at most ``EXTRAPOLATE_MS``: a simulator that falls behind real time (a busy host) stops
    this clock instead of letting the stream run ahead of the drone.
    """

    def __init__(self, streams: DroneStreams) -> None:
        self.streams = streams
        self._last_raw: int | None = None
        self._wraps = 0

    def now_ms(self) -> float:
        s = self.streams.latest()
        if s is None:
            raise LinkError("no telemetry from the drone to pace the replay on")
        raw = int(s.onboard_ms)
        if self._last_raw is not None and raw < self._last_raw - ONBOARD_CLOCK_WRAP_MS // 2:
            self._wraps += 1
        self._last_raw = raw
        since = min(max(time.time() - s.host_t, 0.0) * 1000.0, EXTRAPOLATE_MS)
        return raw + self._wraps * ONBOARD_CLOCK_WRAP_MS + since


def replay_via_link(flight: RealFlight, controller: str, gains: MellingerGains, gains_id: str,
                    uri: str = DEFAULT_URI, limits: FlightLimits | None = None,
                    progress: Progress | None = None) -> LinkReplay:
    """Fly ``flight``'s setpoint stream on the drone at ``uri`` (a ``sim://`` one: the
    translation of frames assumes the drone starts at rest at its origin).

    Setpoints are paced on the drone's clock (:class:`DroneClock`), so a simulator slowed
    by a busy host still receives them at their recorded intervals of its own time; the
    flight is sampled on that clock too.
    """
    if not uri.startswith("sim://"):
        raise ConfigError(f"replay flies the simulated Crazyflie only (sim://…), not {uri}")
    limits = limits or FlightLimits()
    org = sim_origin(flight)
    sp = flight.setpoint
    first, last = sp.window
    rows = range(first, min(last + 1, len(flight.t)))
    rel = (sp.pos - org).tolist()
    yaw = sp.yaw.tolist()
    times = flight.t.tolist()
    sent_host = np.full(len(flight.t), np.nan)
    sent_drone = np.full(len(flight.t), np.nan)
    drone = connect(uri, limits.connect_timeout_s)
    try:
        streams = DroneStreams(drone, None, period_ms=10)
        streams.start()
        if not streams.has_truth:
            raise LinkError(f"{uri} logs no simTruth: replay needs the simulator's ground truth")
        report = preflight.PreflightReport()
        _select(drone, controller, gains, gains_id)
        preflight.reset_and_converge(drone, streams, limits, report)
        session = FlightSession(drone, streams, limits)
        clock = DroneClock(streams)
        late: list[float] = []
        origin = clock.now_ms()
        for n, i in enumerate(rows):
            target = origin + 1000.0 * (times[i] - times[first])
            now = clock.now_ms()
            while now < target:
                drone.check_link()
                time.sleep(min(0.002, max(0.0002, (target - now) / 2000.0)))
                now = clock.now_ms()
            late.append(now - target)
            sent_drone[i] = now
            if i < last:
                sent_host[i] = session.send(np.array(rel[i]), yaw=yaw[i])
            else:
                sent_host[i] = time.time()
                session.stop_motors("the recorded setpoints end: the real motors stopped here")
            if progress is not None and n % 50 == 0:
                progress(n, len(rows))
        if last == len(flight.t):
            session.stop_motors("end of the replayed part of the flight")
        # let the drone drop and settle (after a cut-off slice, just the last packets arrive)
        tail_s = TAIL_S if last < len(flight.t) else 0.2
        until = origin + 1000.0 * (times[rows[-1]] - times[first] + tail_s)
        give_up = time.monotonic() + 5.0 * tail_s + 1.0
        while clock.now_ms() < until and time.monotonic() < give_up:
            time.sleep(0.01)
        if progress is not None:
            progress(len(rows), len(rows))
    finally:
        drone.close()
    return _sampled(flight, streams, org, sent_drone, sent_host, origin, late, drone, report, controller, uri)


def _on_drone_clock(series: Any) -> tuple[np.ndarray, np.ndarray]:
    _, ms, values = series.arrays()
    return unwrap_onboard_ms(ms), values


def _sampled(flight: RealFlight, streams: DroneStreams, org: np.ndarray, sent_drone: np.ndarray,
             sent_host: np.ndarray, origin: float, late: list[float], drone: Drone,
             report: preflight.PreflightReport, controller: str, uri: str) -> LinkReplay:
    """The flight on the real flight's samples: each one's state at the drone time its setpoint
    went out (before the stream, at rest; after it, at the recorded intervals)."""
    ms_truth, truth = _on_drone_clock(streams.truth)
    ms_state, state = _on_drone_clock(streams.state)
    ms_att, att = _on_drone_clock(streams.attitude)
    if len(ms_truth) < 2 or len(ms_state) < 2 or len(ms_att) < 2:
        raise LinkError(f"too little telemetry from {uri} to sample the replay")
    sp = flight.setpoint
    first, _ = sp.window
    k = np.arange(len(flight.t))
    at = np.where(np.isfinite(sent_drone), sent_drone, origin + 1000.0 * (flight.t - flight.t[first]))
    at[k < first] = ms_truth[0]
    pos = _interp(at, ms_truth, truth) + org
    vel = _interp(at, ms_state, state[:, 3:6])
    rpy = _interp(at, ms_att, np.unwrap(att[:, 0:3], axis=0))
    est = _interp(ms_truth, ms_state, state[:, 0:3])
    keep = (ms_truth >= ms_state[0]) & (ms_truth <= ms_state[-1])
    err = float(np.sqrt(np.mean(np.sum((est[keep] - truth[keep]) ** 2, axis=1)))) if keep.any() else math.nan
    trace = ReplayTrace(t=flight.t.copy(), pos=pos, vel=vel, quat=_quat(rpy), pwm=np.zeros((len(k), 4)),
                        ref=sp.pos.copy(), active=sp.active.copy(),
                        meta={"controller": controller, "path": "link", "uri": uri})
    host_span = float(np.nanmax(sent_host) - np.nanmin(sent_host))
    drone_span = float(np.nanmax(sent_drone) - np.nanmin(sent_drone)) / 1000.0
    return LinkReplay(trace=trace, uri=uri, connect_s=drone.connect_s, converge_s=report.converge_s,
                      setpoints_sent=int(np.isfinite(sent_host).sum()), late_max_ms=max(late),
                      late_median_ms=float(np.median(late)), sent_span_s=drone_span,
                      host_span_s=host_span, state_samples=len(ms_state), estimate_error_rms_m=err)
