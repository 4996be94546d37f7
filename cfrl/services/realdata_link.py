"""Replay a real flight's setpoints through the simulated Crazyflie, over cflib.

The drone receives the stream as a real one would: cflib Commander position setpoints
(x, y, z, yaw), sent at the recorded times (paced by the wall clock), then a stop setpoint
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

import numpy as np

from cfrl.config import FlightLimits
from cfrl.control.gains import MellingerGains
from cfrl.errors import ConfigError, FlightError, LinkError
from cfrl.flight import paramio, preflight
from cfrl.flight import params as fparams
from cfrl.flight.connection import Drone, connect
from cfrl.flight.session import FlightSession
from cfrl.flight.streams import DroneStreams
from cfrl.realdata.flight import RealFlight
from cfrl.sim.replay import TAIL_S, ReplayTrace, sim_origin

DEFAULT_URI = "sim://?deck=lighthouse"
PID = 1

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
    """Largest delay of a setpoint behind its recorded time, ms (pacing by the wall clock)."""
    late_median_ms: float
    """Median delay of the setpoints behind their recorded times, ms."""
    sent_span_s: float
    """Host time from the first setpoint sent to the last (the recorded span, when on time)."""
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


def replay_via_link(flight: RealFlight, controller: str, gains: MellingerGains, gains_id: str,
                    uri: str = DEFAULT_URI, limits: FlightLimits | None = None,
                    progress: Progress | None = None) -> LinkReplay:
    """Fly ``flight``'s setpoint stream on the drone at ``uri`` (a ``sim://`` one: the
    translation of frames assumes the drone starts at rest at its origin)."""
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
    sent = np.full(len(flight.t), np.nan)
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
        late: list[float] = []
        start = time.monotonic()
        host0 = time.time()
        for n, i in enumerate(rows):
            target = start + (times[i] - times[first])
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            late.append(time.monotonic() - target)
            drone.check_link()
            if i < last:
                sent[i] = session.send(np.array(rel[i]), yaw=yaw[i])
            else:
                sent[i] = time.time()
                session.stop_motors("the recorded setpoints end: the real motors stopped here")
            if progress is not None and n % 50 == 0:
                progress(n, len(rows))
        if last == len(flight.t):
            session.stop_motors("end of the replayed part of the flight")
        time.sleep(TAIL_S if last < len(flight.t) else 0.2)
        if progress is not None:
            progress(len(rows), len(rows))
    finally:
        drone.close()
    t_truth, _, truth = streams.truth.arrays()
    t_state, _, state = streams.state.arrays()
    t_att, _, att = streams.attitude.arrays()
    if len(t_truth) < 2 or len(t_state) < 2 or len(t_att) < 2:
        raise LinkError(f"too little telemetry from {uri} to sample the replay")
    # host time of each real sample in the simulated flight: when its setpoint went out;
    # before the stream, the drone stood still; after it, sample the recorded span on
    k = np.arange(len(flight.t))
    host = np.where(np.isfinite(sent), sent, host0 + (flight.t - flight.t[first]))
    host[k < first] = t_truth[0]
    pos = _interp(host, t_truth, truth) + org
    vel = _interp(host, t_state, state[:, 3:6])
    rpy = _interp(host, t_att, np.unwrap(att[:, 0:3], axis=0))
    est = _interp(t_truth, t_state, state[:, 0:3])
    keep = (t_truth >= t_state[0]) & (t_truth <= t_state[-1])
    err = float(np.sqrt(np.mean(np.sum((est[keep] - truth[keep]) ** 2, axis=1)))) if keep.any() else math.nan
    trace = ReplayTrace(t=flight.t.copy(), pos=pos, vel=vel, quat=_quat(rpy), pwm=np.zeros((len(k), 4)),
                        ref=sp.pos.copy(), active=sp.active.copy(),
                        meta={"controller": controller, "path": "link", "uri": uri})
    return LinkReplay(trace=trace, uri=uri, connect_s=drone.connect_s, converge_s=report.converge_s,
                      setpoints_sent=int(np.isfinite(sent).sum()), late_max_ms=1000.0 * max(late),
                      late_median_ms=1000.0 * float(np.median(late)),
                      sent_span_s=float(np.nanmax(sent) - np.nanmin(sent)),
                      state_samples=len(t_state), estimate_error_rms_m=err)
