"""A trajectory flown by the drone itself: uploaded to its trajectory memory and started with
the high-level commander, so no setpoint is streamed while it flies.

A streamed trajectory is only as smooth as the host's pace: a host that stalls (a busy
laptop, a slow radio, a simulated drone sharing two cores with the suite) leaves the drone on
a stale setpoint and then jumps it forward.  Uploaded, the pieces (:mod:`cfrl.control.
poly_pieces`) are evaluated by the drone's planner on its own clock, as crazyswarm and
Bitcraze's ``autonomous_sequence_high_level.py`` fly, and the host only watches: the safety
rules run on every telemetry sample, and the reference is recorded at the trajectory time the
drone is at.  The flight is judged on the drone's clock from the tick its planner took the
start: ``sim://`` journals it; on any drone that logs ``ctrltarget`` (the firmware does) it is
read off the controller's setpoints (:func:`start_from_targets`); else the host's clock is
mapped onto the drone's.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

import numpy as np
from cflib.crazyflie.mem import MemoryElement
from cflib.crazyflie.mem.trajectory_memory import Poly4D

from cfrl.control.poly_pieces import PIECE_BYTES, Piece
from cfrl.control.trajectories import Helix
from cfrl.errors import FlightError, LinkError, PreflightError
from cfrl.flight import units
from cfrl.flight.session import FlightSession
from cfrl.flight.trajectory import (
    HOLD_END_S,
    SETTLE_S,
    TrajectoryFlight,
    climb_to_start,
    judged_flight,
)

TRAJECTORY_ID = 1
"""The definition id the upload is flown under (the firmware keeps 0…30)."""
START_COMMANDS = (5, 13)
"""``COMMAND_START_TRAJECTORY`` and its version 2 (``crtp_commander_high_level.c``)."""
UPLOAD_TIMEOUT_S = 5.0
"""A 31-piece upload is 4 092 bytes, about 170 memory-write packets: a second on a radio."""
SLOW_CLOCK_FACTOR = 3.0
"""The host waits this many times the trajectory's length (drone time) before giving up: a
simulated drone on a busy host runs its clock at a fraction of the wall clock's pace."""
REFERENCE_PERIOD_S = 0.02


def upload(session: FlightSession, pieces: list[Piece]) -> None:
    """Write ``pieces`` to the drone's trajectory memory at address 0 and define them as
    :data:`TRAJECTORY_ID`; PreflightError when the drone has no (or too small a) trajectory
    memory, LinkError when the write fails or does not finish in :data:`UPLOAD_TIMEOUT_S`."""
    mems = session.cf.mem.get_mems(MemoryElement.TYPE_TRAJ)
    if not mems:
        raise PreflightError("the drone has no trajectory memory to upload to (its firmware's "
                             "high-level commander takes no uploads): fly without --uploaded")
    mem = mems[0]
    need = PIECE_BYTES * len(pieces)
    if need > mem.size:
        raise PreflightError(f"the trajectory needs {need} bytes; the drone's trajectory memory "
                             f"holds {mem.size}")
    mem.trajectory = [Poly4D(p.duration_s, *(Poly4D.Poly([float(v) for v in p.coeffs[i]])
                                             for i in range(4))) for p in pieces]
    done = threading.Event()
    ok: list[bool] = []

    def finished(*_: object) -> None:
        ok.append(True)
        done.set()

    session.event("upload", f"{len(pieces)} pieces, {need} bytes")
    mem.write_data(finished, write_failed_cb=lambda *_: done.set())
    if not done.wait(UPLOAD_TIMEOUT_S) or not ok:
        raise LinkError("uploading the trajectory to the drone's memory "
                        + ("failed" if done.is_set() else f"did not finish in {UPLOAD_TIMEOUT_S:g} s"))
    session.drone.check_link()
    session.record("hl_command", "define_trajectory", {"id": TRAJECTORY_ID, "offset": 0,
                                                       "pieces": len(pieces)})
    session.cf.high_level_commander.define_trajectory(TRAJECTORY_ID, 0, len(pieces))


def _start_tick(session: FlightSession, after_ms: int) -> int | None:
    """The onboard ms the drone's planner took the start, from ``sim://``'s journal; None
    elsewhere or before it is taken.  FlightError when the drone refused it."""
    journal = session.drone.received_hl_commands()
    for ms, cmd, err in journal or ():
        if cmd in START_COMMANDS and ms >= after_ms:
            if err:
                raise FlightError(f"the drone refused the uploaded trajectory (errno {err})")
            return int(ms)
    return None


TARGET_FIT_M = 0.005
"""The logged targets must follow the trajectory this closely (RMS, m) at the start found from
them, or the start is not trusted: the drone's planner flew something else."""
SEARCH_MS = 3000
"""How long after the start command was sent the planner may have taken it, ms (a drone
whose clock fell behind takes it later on its own clock than the telemetry suggests)."""


def start_from_targets(onboard_ms: np.ndarray, targets: np.ndarray, traj: Helix, duration_s: float,
                       sent_ms: int) -> int | None:
    """The onboard ms at which the drone's planner started ``traj``, read off the controller's
    logged position setpoints (``ctrltarget``: ``onboard_ms``, ``targets`` (N, 3) m): the start
    (1 ms steps, from 50 ms before ``sent_ms`` to :data:`SEARCH_MS` after) at which they agree
    best with the trajectory, held at its start before it and at its end after.  The planner's
    output, not the drone's response, is aligned, so a drone that lags its reference is still
    judged for it.  None when too few targets or none follows the trajectory within
    :data:`TARGET_FIT_M`."""
    ms = np.asarray(onboard_ms, dtype=float)
    pos = np.asarray(targets, dtype=float).reshape(-1, 3)
    k = (ms >= sent_ms - 100) & (ms <= sent_ms + SEARCH_MS + 1000.0 * duration_s + 1000.0)
    ms, pos = ms[k], pos[k]
    if len(ms) < 20:
        return None
    best, best_err = None, math.inf
    candidates = np.arange(sent_ms - 50, sent_ms + SEARCH_MS + 1, 1.0)
    for chunk in np.array_split(candidates, max(1, len(candidates) // 100)):
        tt = np.clip((ms[None, :] - chunk[:, None]) / 1000.0, 0.0, duration_s)
        pred = np.asarray(traj.sample(tt.ravel())[0]).reshape(len(chunk), len(ms), 3)
        err = np.mean(np.sum((pred - pos[None]) ** 2, axis=2), axis=1)
        i = int(np.argmin(err))
        if err[i] < best_err:
            best, best_err = int(chunk[i]), float(err[i])
    return best if math.sqrt(best_err) <= TARGET_FIT_M else None


def fly_uploaded(session: FlightSession, traj: Helix, pieces: list[Piece], label: str,
                 ready: Callable[[FlightSession, np.ndarray], None] | None = None) -> TrajectoryFlight:
    """Upload ``pieces`` (``traj`` fitted), take off to its start, start it with the high-level
    commander and wait, on the drone's clock, for its end and :data:`HOLD_END_S` more; the
    session lands.  Judged as :func:`cfrl.flight.trajectory.fly` judges a streamed flight.

    ``ready(session, start)``: called at the start (m) after the climb, before the start
    command; it returns when the trajectory may begin, streaming nothing (the planner holds
    the drone: the fleet's shared start, :meth:`~cfrl.flight.fleet_sync.StartLine.wait_in_hover`)."""
    duration_s = float(sum(p.duration_s for p in pieces))
    start = np.asarray(traj.sample(0.0)[0], dtype=float)
    upload(session, pieces)  # on the ground: a failed upload flies nothing
    climb_to_start(session, start)
    session.sleep(SETTLE_S)  # the planner holds the start: nothing to stream
    if ready is not None:
        ready(session, start)
    if session.recorder is not None:
        session.record("reference_path", np.asarray(traj.sample(np.linspace(0.0, duration_s, 200))[0]))
    # the controller's setpoint dates the start on the drone's clock where no journal does
    targets = session.streams.start_target()
    here = session.streams.latest()
    if here is None:
        raise FlightError("no state telemetry to start the uploaded trajectory on")
    sent_ms = int(here.onboard_ms)
    session.event("trajectory_start", label)
    session.record("hl_command", "start_trajectory", {"id": TRAJECTORY_ID, "time_scale": 1.0,
                                                      "relative": False})
    t0 = time.time()
    session.cf.high_level_commander.start_trajectory(TRAJECTORY_ID, 1.0, relative_position=False)
    start_ms = _wait(session, traj, duration_s, sent_ms, label)
    from_targets = None
    if targets:
        _, t_ms, t_pos = session.streams.snapshot("target")
        if len(t_ms):
            from_targets = start_from_targets(units.unwrap_onboard_ms(t_ms), t_pos, traj, duration_s,
                                              sent_ms)
    starts = {"journal_ms": start_ms, "targets_ms": from_targets}
    if start_ms is None:
        start_ms = from_targets
    clock = None
    if start_ms is not None:
        clock = (np.array([start_ms, start_ms + 1000.0 * duration_s]), np.array([0.0, duration_s]))
    flight = judged_flight(session, traj, t0, duration_s, clock)
    flight.planner_start = starts
    return flight


def _wait(session: FlightSession, traj: Helix, duration_s: float, sent_ms: int,
          label: str) -> int | None:
    """Watch the drone fly until its clock is :data:`HOLD_END_S` past the end, recording the
    reference where it is, and mark ``trajectory_end`` when the drone's clock passes the end
    (as a streamed flight marks it when its stream ends, before its hold); the start tick from
    the journal (None off ``sim://``)."""
    end_s = duration_s + HOLD_END_S
    ended = False
    limit_s = SLOW_CLOCK_FACTOR * end_s + 5.0
    deadline = time.monotonic() + limit_s
    start_ms: int | None = None
    next_ask = next_rec = 0.0
    sim = session.drone.received_hl_commands() is not None
    while True:
        session.check(True)
        now = time.monotonic()
        if sim and start_ms is None and now >= next_ask:
            start_ms = _start_tick(session, sent_ms)
            next_ask = now + 0.1
        s = session.streams.latest()
        at = float("nan") if s is None else (int(s.onboard_ms) - (start_ms or sent_ms)) / 1000.0
        known = start_ms is not None or not sim
        if not ended and known and math.isfinite(at) and at >= duration_s:
            session.event("trajectory_end", label)
            ended = True
        if ended and at >= end_s:
            return start_ms
        if now >= next_rec and math.isfinite(at):
            tt = min(max(at, 0.0), duration_s)
            pos, vel, _ = traj.sample(tt)
            session.record("reference", tt, pos, vel, host_t=time.time())
            session.say(f"{label} {tt:4.1f}/{duration_s:g} s (on board)", tt / duration_s)
            next_rec = now + REFERENCE_PERIOD_S
        if now > deadline:
            raise FlightError(f"the drone's clock did not reach the end of the uploaded {label} "
                              f"({end_s:.1f} s) within {limit_s:.0f} s")
        time.sleep(0.01)


__all__ = ["TRAJECTORY_ID", "fly_uploaded", "upload"]
