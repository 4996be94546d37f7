"""A trajectory flight is judged on the drone's clock: each sample's reference is the trajectory
at the time of the setpoints the drone had taken by its onboard timestamp (what the simulated
firmware recorded), not at the host's clock.

The drones here are made up from their definition: one that flies exactly what it received, when
it received it, on its own clock, and one that lags what it received by a fixed time.  The first
must score (near) zero error however irregular its clock was against the host's; the second
must score the error its lag gives on the helix, worked by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfrl.analysis.metrics import tracking
from cfrl.control.trajectories import Helix, Step
from cfrl.flight.trajectory import drone_clock, judge

P_S = 0.02  # the stream's period, 50 Hz
HELIX = Helix(radius=0.3, height=0.5, turns=1.0, duration=5.0, z0=0.5)


class Streams:
    """What :func:`judge` reads: ``snapshot(which)`` → (host s, onboard ms, values)."""

    def __init__(self, host: np.ndarray, onboard: np.ndarray, pos: np.ndarray) -> None:
        self._s = (host, onboard, np.hstack([pos, np.zeros_like(pos)]))

    def snapshot(self, which: str):
        return self._s


def _f32(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, dtype=np.float32).astype(float)


def _slow_drone_flight(lag_s: float):
    """A helix streamed on time by the host (50 Hz from host time 100 s) to a simulated drone
    whose clock runs at 90 % of the wall clock (a starved simulation falling behind without
    skipping): it takes setpoint j at onboard 5000 + 18 j ms.  It flies exactly what it
    received, ``lag_s`` behind: at onboard time τ it is where the helix is at the setpoints'
    time for τ, minus the lag.  Its 100 Hz telemetry reaches the host as soon as it is made."""
    n = int(round(HELIX.duration / P_S)) + 1
    tt = np.arange(n) * P_S
    sent = _f32(np.asarray(HELIX.sample(tt)[0]))
    a0 = 5000.0
    arrivals = a0 + 0.9 * 1000.0 * tt
    record = [(int(round(a)), tuple(q)) for a, q in zip(arrivals, sent, strict=True)]
    onboard = np.arange(a0 - 500, arrivals[-1] + 500, 10.0)
    told = (onboard - a0) / 900.0  # the trajectory time the drone had been told by then
    pos = np.asarray(HELIX.sample(told - lag_s)[0])
    host = 100.0 + (onboard - a0) / 900.0 + 0.001  # made at that wall time, 1 ms of link
    streamed = [(float(t), q) for t, q in zip(tt, sent, strict=True)]
    return streamed, record, Streams(host, onboard, pos)


def test_a_drone_that_flew_what_it_received_scores_zero_on_its_own_clock():
    streamed, record, streams = _slow_drone_flight(lag_s=0.0)
    clock = drone_clock(streamed, record)
    assert clock is not None
    j = judge(streams, "state", HELIX, 100.0, HELIX.duration, clock)
    m = tracking(j.pos, j.ref)
    # exact (its ticks fall on whole ms here; a rounded tick would cost ≤ 0.5 ms × 0.4 m/s)
    assert m.rmse_3d_m < 3e-4, m
    assert len(j) == 451  # every 10 ms sample of its 4.5 s of onboard time on the helix
    # the host's clock would have failed it: the drone's slow clock reads as a 0.5 s lag
    host = judge(streams, "state", HELIX, 100.0, HELIX.duration)
    assert tracking(host.pos, host.ref).rmse_3d_m > 0.03


def test_a_drone_that_lags_what_it_received_still_fails():
    streamed, record, streams = _slow_drone_flight(lag_s=0.15)
    j = judge(streams, "state", HELIX, 100.0, HELIX.duration, drone_clock(streamed, record))
    m = tracking(j.pos, j.ref)
    # 0.15 s behind on the helix: a chord of the circle (radius 0.3 m, 5 s a turn) and 15 mm
    # of climb, the same at every point: 2 r sin(w lag / 2) in x-y
    w = 2 * math.pi / HELIX.duration
    chord = 2 * 0.3 * math.sin(w * 0.15 / 2)
    expected = math.hypot(chord, 0.5 / HELIX.duration * 0.15)
    assert m.rmse_3d_m == pytest.approx(expected, rel=0.05)
    assert expected > 0.05  # far outside the flight tests' 3 cm


def test_a_flat_start_like_the_settling_before_it_is_pinned_by_the_step():
    # a step: settling at the start (25 setpoints), the step's flat first 0.5 s, the step,
    # then holding the end: only the step pins where the stream sits in the drone's record
    step = Step(start=(0.0, 0.0, 0.5), axis=2, size=0.2, t_step=0.5, duration=1.0)
    tt = np.arange(51) * P_S
    sent = _f32(np.asarray(step.sample(tt)[0]))
    received = [sent[0]] * 25 + list(sent) + [sent[-1]] * 25
    ticks = 3000 + 20 * np.arange(len(received)) + np.arange(len(received)) % 3  # jittered
    record = [(int(t), tuple(q)) for t, q in zip(ticks, received, strict=True)]
    streamed = [(float(t), q) for t, q in zip(tt, sent, strict=True)]
    # searched all through, near the end (25 sent after it), or with those 25 not taken yet
    for rec, after in ((record, None), (record, 25), (record[:-25], 25)):
        clock = drone_clock(streamed, rec, after)
        assert clock is not None
        ms, when = clock
        np.testing.assert_array_equal(ms, ticks[25:76])  # the stream's own 51, not the settling's
        assert when[np.searchsorted(ms, ticks[50])] == pytest.approx(step.t_step)


def test_a_setpoint_the_link_lost_leaves_only_itself_out():
    tt = np.arange(101) * P_S
    sent = _f32(np.asarray(HELIX.sample(tt)[0]))
    received = [sent[0]] * 25 + list(sent) + [sent[-1]] * 25
    ticks = 3000 + 20 * np.arange(len(received))
    lost = 25 + 70
    record = [(int(t), tuple(q)) for i, (t, q) in enumerate(zip(ticks, received, strict=True))
              if i != lost]
    clock = drone_clock([(float(t), q) for t, q in zip(tt, sent, strict=True)], record, 25)
    assert clock is not None
    ms, when = clock
    np.testing.assert_array_equal(ms, np.delete(ticks[25:126], 70))
    np.testing.assert_allclose(when, np.delete(tt, 70))


def test_no_record_or_one_without_the_stream_leaves_the_host_clock():
    tt = np.arange(20) * P_S
    sent = _f32(np.asarray(HELIX.sample(tt)[0]))
    streamed = [(float(t), q) for t, q in zip(tt, sent, strict=True)]
    assert drone_clock(streamed, None) is None
    assert drone_clock(streamed, []) is None
    # a record that holds a quarter of the stream: the link lost too much to trust it
    assert drone_clock(streamed, [(i * 20, tuple(q)) for i, q in enumerate(sent[::4])]) is None
