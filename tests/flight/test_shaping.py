"""Setpoint shaping against the firmware-faithful Mellinger and physics (no link).

The shaped position-only setpoints must make the drone fly the helix as well as the full
feed-forward (position, velocity, acceleration) does, and far better than plain position
setpoints, which lag the moving reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pytest

from cfrl.analysis.metrics import tracking
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix
from cfrl.flight.shaping import PositionLoopGains, SetpointShaper
from cfrl.sim.closed_loop import fly

RATE_HZ = 50.0


@dataclass(frozen=True)
class Streamed:
    """What the drone receives: ``helix`` streamed at 50 Hz (zero-order hold), either shaped
    position-only setpoints or plain ones."""

    helix: Helix
    shaped: bool
    name: str = field(default="streamed")

    @property
    def duration(self) -> float:
        return self.helix.duration

    def _table(self) -> np.ndarray:
        n = int(self.helix.duration * RATE_HZ) + 1
        ts = np.arange(n) / RATE_HZ
        p, v, a = self.helix.sample(ts)
        if not self.shaped:
            return p
        sh = SetpointShaper(PositionLoopGains.from_params(FIRMWARE_DEFAULTS.to_params()), 1 / RATE_HZ)
        return np.array([sh.shape(p[i], v[i], a[i]) for i in range(n)])

    def sample(self, t):
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        table = self._table()
        idx = np.clip(np.floor(tt * RATE_HZ + 1e-9).astype(int), 0, len(table) - 1)
        p = table[idx]
        z = np.zeros_like(p)
        return (p[0], z[0], z[0]) if np.ndim(t) == 0 else (p, z, z)


def _rmse(trace, helix: Helix) -> dict[str, float]:
    ref = helix.sample(trace.t)[0]
    return tracking(trace.pos, ref).rmse_m


@pytest.mark.timeout(120)
def test_shaped_position_setpoints_track_like_full_feedforward():
    helix = Helix()
    full = _rmse(fly(helix, FIRMWARE_DEFAULTS, backend="numpy"), helix)
    shaped = _rmse(fly(Streamed(helix, shaped=True), FIRMWARE_DEFAULTS, backend="numpy",
                       start=helix.sample(0.0)[0]), helix)
    plain = _rmse(fly(Streamed(helix, shaped=False), FIRMWARE_DEFAULTS, backend="numpy",
                      start=helix.sample(0.0)[0]), helix)
    for a in "xyz":
        # Within 5 mm of what the full feed-forward achieves on every axis ...
        assert shaped[a] < full[a] + 0.005, (a, shaped, full)
    # ... while plain position setpoints lag the circle by several centimetres.
    assert plain["x"] > 0.03 and plain["y"] > 0.03, plain
    assert max(shaped["x"], shaped["y"]) < 0.3 * min(plain["x"], plain["y"])


def test_shaper_offset_solves_the_position_loop_equation():
    g = PositionLoopGains.from_params(FIRMWARE_DEFAULTS.to_params())
    dt = 0.02
    sh = SetpointShaper(g, dt)
    vel = np.array([0.2, -0.1, 0.05])
    acc = np.array([0.5, 0.0, -0.2])
    kp = np.array([g.kp_xy, g.kp_xy, g.kp_z])
    kd = np.array([g.kd_xy, g.kd_xy, g.kd_z])
    ki = np.array([g.ki_xy, g.ki_xy, g.ki_z])
    integral = np.zeros(3)
    for _ in range(5):
        u = sh.shape(np.zeros(3), vel, acc)
        integral += u * dt
        # kp·u + ki·∫u equals the force the feed-forward would have added.
        np.testing.assert_allclose(kp * u + ki * integral, kd * vel + g.mass * acc, rtol=1e-12)
    np.testing.assert_allclose(sh.offset_integral, integral, rtol=1e-12)


def test_shaper_is_transparent_without_motion():
    sh = SetpointShaper(PositionLoopGains.from_params(FIRMWARE_DEFAULTS.to_params()), 0.02)
    p = np.array([0.1, -0.2, 0.7])
    np.testing.assert_array_equal(sh.shape(p, np.zeros(3), np.zeros(3)), p)


def test_shaper_refuses_a_zero_proportional_gain():
    params = {**FIRMWARE_DEFAULTS.to_params(), "ctrlMel.kp_xy": 0.0}
    with pytest.raises(ValueError, match="kp_xy"):
        PositionLoopGains.from_params(params)


def test_shaper_integral_holds_at_the_firmwares_clamp():
    # A long constant push (3 m/s² on z for 10 s at 50 Hz) drives ∫u past i_range_z (0.4 m·s):
    # unclamped, ∫u would rise as (m·a/ki)(1 − e^(−ki·t/kp)), 1.74 m·s × (1 − e^(−0.04 t)),
    # past 0.4 at t ≈ 6.5 s.  The firmware's integrator stops at the clamp, so the shaper's
    # must too, and the offset must still give the feed-forward's force, kp·u + ki·i_range.
    g = PositionLoopGains.from_params(FIRMWARE_DEFAULTS.to_params())
    dt = 0.02
    sh = SetpointShaper(g, dt)
    acc = np.array([0.0, 0.0, 3.0])
    for _ in range(500):
        u = sh.shape(np.zeros(3), np.zeros(3), acc)
    assert sh.offset_integral[2] == g.i_range_z
    np.testing.assert_allclose(g.kp_z * u[2] + g.ki_z * g.i_range_z, g.mass * acc[2], rtol=1e-12)
    np.testing.assert_array_equal(u[:2], 0.0)


def test_shaping_gains_are_read_as_every_gain_set_is():
    # out-of-bounds values from the drone are refused as a gain file's would be, and the
    # position loop's gains must all be there
    from cfrl.errors import GainError

    with pytest.raises(GainError, match="kd_xy"):
        PositionLoopGains.from_params({**FIRMWARE_DEFAULTS.to_params(), "ctrlMel.kd_xy": float("nan")})
    partial = {k: v for k, v in FIRMWARE_DEFAULTS.to_params().items() if k != "ctrlMel.ki_z"}
    with pytest.raises(ValueError, match="ctrlMel.ki_z"):
        PositionLoopGains.from_params(partial)
    g = PositionLoopGains.from_params({**FIRMWARE_DEFAULTS.to_params(), "stabilizer.controller": 2})
    assert g.to_dict() == FIRMWARE_DEFAULTS.to_dict()
