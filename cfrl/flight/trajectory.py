"""Trajectory test flights over a :class:`~cfrl.flight.session.FlightSession`: the report's
helix at constant speed and its step test, judged from the drone's own telemetry.

Each flight takes off, flies to the trajectory's start with the high-level commander,
streams the trajectory's setpoints (with velocity and acceleration feed-forward when the
session uses full-state setpoints), holds the end briefly, and leaves the landing to the
session.  The flight keeps the state-estimate samples whose onboard time falls inside the
trajectory, each beside the reference at that time; on the simulator the ``simTruth``
samples are kept the same way, so an estimator's drift (Flow deck) shows as the gap between
the two.  The metrics over them are computed by the caller (``cfrl.services.fly``), which
joins this layer to ``cfrl.analysis``.

Which time is "that time" is the drone's, where the drone can say: the simulated drone records
when (on its own clock) it took each setpoint (:meth:`Drone.received_setpoints
<cfrl.flight.connection.Drone.received_setpoints>`), so each sample's trajectory time comes
from the setpoints the drone had received by its onboard timestamp (:func:`drone_clock`), not
from when the host meant to send them.  A host starved of CPU that sends late, or a simulated
drone whose clock fell behind the wall clock, then does not count against the drone; a drone
that tracks what it received badly still does.  Elsewhere (a real drone, ``cfrl sim serve``)
the onboard clock is mapped onto the host's, once over the whole series.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from cfrl.control.trajectories import Helix, Step
from cfrl.errors import FlightError
from cfrl.flight import units
from cfrl.flight.session import FlightSession
from cfrl.flight.streams import DroneStreams

TAKEOFF_SPEED_M_S = 0.3
APPROACH_SPEED_M_S = 0.3
SETTLE_S = 0.5
HOLD_END_S = 0.5


@dataclass
class Judged:
    """Samples inside a trajectory: ``t`` s since its start, ``pos`` and ``ref`` (N, 3) m;
    ``onboard_s``: each sample's onboard timestamp, s (unwrapped, from the drone's boot)."""

    t: np.ndarray
    pos: np.ndarray
    ref: np.ndarray
    onboard_s: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class TrajectoryFlight:
    """What a trajectory flight measured (estimate and, when offered, ground truth).

    ``clock``: ``"drone"`` when the samples were dated by the setpoints the drone received on
    its own clock (:func:`drone_clock`), ``"host"`` when by the host's; ``taken``: then the
    (onboard ms, trajectory time s) of each setpoint the drone took, else None."""

    t0_host: float
    duration_s: float
    estimate: Judged
    truth: Judged | None
    clock: str = "host"
    taken: tuple[np.ndarray, np.ndarray] | None = None
    planner_start: dict[str, int | None] | None = None
    """An uploaded trajectory's start on the drone's clock, onboard ms, as the simulator's
    journal (``journal_ms``) and the controller's logged setpoints (``targets_ms``) date it."""

    def onboard_at(self, t: float) -> float | None:
        """The onboard time (s) the drone took its first setpoint from trajectory time ``t``
        s on: when a step reached it, on its own clock.  None on the host's clock."""
        if self.taken is None:
            return None
        ms, tt = self.taken
        after = np.flatnonzero(tt >= t - 1e-9)
        return float(ms[after[0]]) / 1000.0 if len(after) else None


MATCH_M = 1e-6
"""A recorded setpoint is the one sent when their decoded positions agree this closely, m
(both sides hold the same float32 or whole-millimetre value; this only absorbs rounding)."""
MIN_MATCHED = 0.9
"""Below this fraction of a stream's setpoints found in the drone's record (a lossy link),
the drone's clock is not trusted and the host's is used."""


def drone_clock(streamed: list[tuple[float, np.ndarray]],
                received: list[tuple[int, tuple[float, ...]]] | None,
                sent_after: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(onboard ms, trajectory time s) of the streamed setpoints the drone took, in order.

    ``streamed``: (trajectory time, decoded position) of each setpoint sent, in order
    (:attr:`FlightSession.streamed`); ``received``: (onboard ms, position) of every setpoint
    the drone accepted, in order.  The stream is found in the record where the most of its
    positions line up one after another (a stream that starts or ends like its neighbours,
    a step's flat start, is pinned by the positions that change), then walked forward so a
    setpoint the link lost only skips itself.  ``sent_after``: how many setpoints were sent
    after the stream, when known: the stream is then looked for only near the record's end
    (its place moves by what the link lost or has not delivered yet).  None when the record
    is missing or holds too few of them (under :data:`MIN_MATCHED`)."""
    if not received or not streamed:
        return None
    sent = np.array([q for _, q in streamed], dtype=float).reshape(-1, 3)
    tt = np.array([t for t, _ in streamed], dtype=float)
    ticks = np.array([r[0] for r in received], dtype=float)
    got = np.array([r[1] for r in received], dtype=float).reshape(-1, 3)
    n, m = len(sent), len(got)
    best, offset = -1, 0
    first, last = -n + 1, m - 1
    if sent_after is not None:
        expected = m - n - sent_after
        first, last = max(first, expected - 2), min(last, expected + n // 10 + sent_after + 10)
    for c in range(first, last + 1):
        lo, hi = max(0, -c), min(n, m - c)
        score = int(np.count_nonzero(np.all(np.abs(got[lo + c:hi + c] - sent[lo:hi]) <= MATCH_M, axis=1)))
        if score > best:
            best, offset = score, c
    ms: list[float] = []
    ts: list[float] = []
    k = offset
    for j in range(n):
        # a lost setpoint leaves the record one short: look a few entries ahead, no further
        for kk in range(max(k, 0), min(k + 4, m)):
            if np.all(np.abs(got[kk] - sent[j]) <= MATCH_M):
                ms.append(ticks[kk])
                ts.append(tt[j])
                k = kk + 1
                break
    if len(ms) < MIN_MATCHED * n:
        return None
    a, t = np.asarray(ms), np.asarray(ts)
    # setpoints taken in one tick (a burst after a stall): the drone holds only the last
    last = np.append(a[1:] != a[:-1], True)
    return a[last], t[last]


def _trajectory_times(onboard_ms: np.ndarray, clock: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Trajectory time (s) at each onboard time: between two setpoints the drone took,
    interpolated; before the first and after the last, onboard time runs on from it."""
    ms, tt = clock
    t = np.interp(onboard_ms, ms, tt)
    before, after = onboard_ms < ms[0], onboard_ms > ms[-1]
    t[before] = tt[0] - (ms[0] - onboard_ms[before]) / 1000.0
    t[after] = tt[-1] + (onboard_ms[after] - ms[-1]) / 1000.0
    return t


def judge(streams: DroneStreams, which: str, traj, t0_host: float, duration_s: float,
          clock: tuple[np.ndarray, np.ndarray] | None = None) -> Judged:
    """The ``which`` series (``state`` or ``truth``) inside [0, duration] of ``traj``, against
    the reference: dated by ``clock`` (:func:`drone_clock`) when given, else by the host's
    clock from ``t0_host``, the host time the trajectory started."""
    host, onboard, vals = streams.snapshot(which)
    if len(host) == 0:
        return Judged(np.empty(0), np.empty((0, 3)), np.empty((0, 3)), np.empty(0))
    onboard_ms = units.unwrap_onboard_ms(onboard)
    if clock is not None:
        t = _trajectory_times(onboard_ms, clock)
    else:
        # The onboard clock, mapped onto host time once over the whole series, dates each
        # sample when it was measured rather than when it arrived.
        t = units.host_times(host, onboard) - t0_host
    k = (t >= 0.0) & (t <= duration_s)
    pos = vals[k, :3]
    ref = traj.sample(t[k])[0] if k.any() else np.empty((0, 3))
    return Judged(t[k], pos, np.asarray(ref, dtype=float).reshape(-1, 3),
                  np.asarray(onboard_ms, dtype=float)[k] / 1000.0)


def climb_to_start(session: FlightSession, start: np.ndarray) -> None:
    """High-level take-off to the start's height, then (when over 3 cm away) go to ``start`` m."""
    z0 = float(start[2])
    session.takeoff(z0, max(1.5, z0 / TAKEOFF_SPEED_M_S))
    here = session.streams.latest()
    dist = float(np.linalg.norm(start - here.pos)) if here is not None else 0.0
    if dist > 0.03:
        session.go_to(start, max(1.0, dist / APPROACH_SPEED_M_S))
    session.event("hover", f"at the start ({start[0]:+.2f}, {start[1]:+.2f}, {start[2]:.2f}) m")


def judged_flight(session: FlightSession, traj, t0: float, duration_s: float,
                  clock: tuple[np.ndarray, np.ndarray] | None) -> TrajectoryFlight:
    """The estimate (and truth) judged inside the trajectory (:func:`judge`); FlightError when
    fewer than half the expected state samples fell inside it."""
    est = judge(session.streams, "state", traj, t0, duration_s, clock)
    truth = (judge(session.streams, "truth", traj, t0, duration_s, clock)
             if session.streams.has_truth else None)
    if len(est) < 0.5 * duration_s * (1000.0 / session.streams.period_ms):
        raise FlightError(f"only {len(est)} state samples during the {duration_s:g} s trajectory; "
                          "telemetry too sparse to judge it")
    return TrajectoryFlight(t0_host=t0, duration_s=duration_s, estimate=est, truth=truth,
                            clock="drone" if clock is not None else "host", taken=clock)


def _climb(session: FlightSession, start: np.ndarray) -> None:
    climb_to_start(session, start)
    # Streamed setpoints take over from here: hold the start a moment so the first judged
    # sample is not the handover.
    end_pos = start.copy()
    session.stream(lambda t: (end_pos, np.zeros(3), np.zeros(3)), SETTLE_S, "settling",
                   record_reference=False)


def fly(session: FlightSession, traj: Helix | Step, duration_s: float, label: str,
        ready: Callable[[FlightSession, np.ndarray], None] | None = None) -> TrajectoryFlight:
    """Take off, fly ``traj`` for ``duration_s`` and hold its end; the session lands.

    ``ready(session, start)``: called at the trajectory's start (m) after the climb, before
    the trajectory; it returns when the trajectory may begin and must keep streaming setpoints
    while it waits (the fleet's shared start, :mod:`cfrl.services.fleet_flight`)."""
    start = np.asarray(traj.sample(0.0)[0], dtype=float)
    _climb(session, start)
    if ready is not None:
        ready(session, start)
    if session.recorder is not None:
        path = np.asarray(traj.sample(np.linspace(0.0, duration_s, 200))[0])
        session.record("reference_path", path)
    session.event("trajectory_start", label)
    t0 = session.stream(traj.sample, duration_s, label)
    streamed, mark = session.streamed, session.setpoints_sent()
    session.event("trajectory_end", label)
    end = np.asarray(traj.sample(duration_s)[0], dtype=float)
    session.stream(lambda t: (end, np.zeros(3), np.zeros(3)), HOLD_END_S, "holding",
                   record_reference=False)
    # what went out after the stream: the keeper's resends (before and after the hold, when
    # the host was slow to start it) and the hold's own setpoints
    after = session.setpoints_sent() - mark
    clock = drone_clock(streamed, session.drone.received_setpoints(), after)
    return judged_flight(session, traj, t0, duration_s, clock)
