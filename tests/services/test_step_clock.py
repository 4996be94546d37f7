"""A step is timed on the drone's own clock from the tick it took the step.

The drone here is made up from its definition: it took the step at onboard 6.000 s and answers
it as a first-order lag of τ = 0.25 s on its own clock, so its 10–90 % rise is τ·ln 9 = 0.549 s
(worked by hand).  Its clock ran ahead of the host's while it climbed and the host caught up
after: in the 0.8 s after the step, 0.3 s of trajectory time reached it in its first 0.6 s and
0.5 s in the next 0.2 s (a starved host sending late, then in a burst).  The host's intent
(trajectory time) then runs at another pace than the drone did; the rise must come out as the
drone flew it, whatever the host's pace, and on the host's clock (no record of the setpoints
taken) as before, from the planned step time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfrl.control.trajectories import Step
from cfrl.flight.trajectory import Judged, TrajectoryFlight
from cfrl.services.fly import step_metrics

TAU = 0.25
STEP = Step(start=(0.0, 0.0, 0.5), axis=2, size=0.5, t_step=1.0, duration=4.0)
AT_MS = 6000.0  # the onboard time the drone took the step


def _warped_taken() -> tuple[np.ndarray, np.ndarray]:
    """(onboard ms, trajectory s) of the setpoints taken: on pace before the step and after
    0.8 s past it, irregular in between (the catch-up above)."""
    ms = np.arange(AT_MS - 1000.0, AT_MS + 3200.0, 20.0)
    since = (ms - AT_MS) / 1000.0
    warp = np.interp(since, [0.0, 0.6, 0.8], [0.0, 0.3, 0.8])
    tt = np.where(since < 0.0, STEP.t_step + since,
                  np.where(since <= 0.8, STEP.t_step + warp, STEP.t_step + 0.8 + (since - 0.8)))
    return ms, tt


def _flight(taken: tuple[np.ndarray, np.ndarray] | None) -> TrajectoryFlight:
    onboard_ms = np.arange(AT_MS - 1000.0, AT_MS + 3000.0, 10.0)
    since = (onboard_ms - AT_MS) / 1000.0
    z = 0.5 + 0.5 * np.where(since < 0.0, 0.0, 1.0 - np.exp(-np.clip(since, 0.0, None) / TAU))
    if taken is not None:
        t = np.interp(onboard_ms, *taken)
    else:
        t = STEP.t_step + since  # the host's clock: onboard time mapped on it, once
    pos = np.stack([np.zeros_like(z), np.zeros_like(z), z], axis=1)
    ref = np.asarray(STEP.sample(t)[0], dtype=float).reshape(-1, 3)
    j = Judged(t, pos, ref, onboard_ms / 1000.0)
    return TrajectoryFlight(t0_host=0.0, duration_s=STEP.duration, estimate=j, truth=j,
                            clock="drone" if taken is not None else "host", taken=taken)


@pytest.mark.parametrize("taken", [_warped_taken(), None], ids=["drone-clock", "host-clock"])
def test_the_rise_is_the_drones_own(taken):
    est, tru = step_metrics(_flight(taken), STEP)
    rise = TAU * math.log(9.0)
    # 10 ms telemetry: each crossing is found to within one sample
    assert est.rise_time_s == pytest.approx(rise, abs=0.011), est
    assert tru is not None and tru.rise_time_s == pytest.approx(rise, abs=0.011), tru
    assert est.overshoot == pytest.approx(0.0, abs=1e-9)


def test_the_step_starts_at_the_first_setpoint_taken_from_the_step_on():
    f = _flight(_warped_taken())
    assert f.onboard_at(STEP.t_step) == pytest.approx(AT_MS / 1000.0)
    assert f.onboard_at(99.0) is None
    assert _flight(None).onboard_at(STEP.t_step) is None
