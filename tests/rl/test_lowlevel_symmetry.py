"""The low-level task's mirror maps hold against the physics: a flight started from the mirror
image of a state, under the mirrored actions, stays the mirror image of the first flight
(the airframe's symmetry, cfrl.model.CF2X's motor layout, not the maps' own code)."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.rl.hover.lowlevel_config import LowLevelEnvConfig
from cfrl.rl.hover.lowlevel_env import LowLevelBatch
from cfrl.rl.hover.lowlevel_symmetry import (
    AXIS_SIGN,
    action_mirror,
    observation_mirror,
)


def _mirror_state(b: LowLevelBatch, mirror: str) -> None:
    """Row 1 of the batch becomes the mirror image of row 0, worked by hand: positions and
    velocities through S, the rotation vector and body rates through −S, rotors swapped."""
    s, S = b.phys.state(), AXIS_SIGN[mirror]
    perm = {"x": [1, 0, 3, 2], "y": [3, 2, 1, 0]}[mirror]
    tgt = b.target
    s.pos[1] = tgt + S * (s.pos[0] - tgt)
    s.vel[1] = S * s.vel[0]
    s.quat[1] = np.r_[-S * s.quat[0, :3], s.quat[0, 3]]
    s.omega[1] = -S * s.omega[0]
    s.rpm[1] = s.rpm[0][perm]
    b.motor_pwm[1] = b.motor_pwm[0][perm]


@pytest.mark.parametrize("approach", ["pure-rl", "rates"])
@pytest.mark.parametrize("mirror", ["x", "y"])
def test_a_mirrored_flight_stays_the_mirror_image(approach: str, mirror: str) -> None:
    cfg = LowLevelEnvConfig(approach=approach)
    b = LowLevelBatch(cfg, n=2, seed=3, randomise=False)
    start = np.array([[0.4, -0.3, 0.8], [0.0, 0.0, 0.0]])
    b.reset(np.ones(2, dtype=bool), start)
    s = b.phys.state()
    s.vel[0] = [0.3, -0.2, 0.1]
    s.omega[0] = [0.4, -0.7, 0.2]
    s.quat[0] = np.array([0.05, -0.08, 0.03, 1.0]) / np.linalg.norm([0.05, -0.08, 0.03, 1.0])
    _mirror_state(b, mirror)
    om, am = observation_mirror(cfg, mirror), action_mirror(cfg, mirror)
    rng = np.random.default_rng(0)
    obs = b.observe()
    for _ in range(40):
        a0 = rng.uniform(-0.3, 0.3, 4)
        obs, *_ = b.step(np.vstack([a0, am(a0[None])[0]]))
        np.testing.assert_allclose(obs[1], om(obs[:1])[0], atol=2e-5)
    # the flight moved: the maps were held on a state far from where it started
    assert np.linalg.norm(b.phys.state().pos[0] - start[0]) > 0.05


@pytest.mark.parametrize("mirror", ["x", "y"])
def test_each_mirror_undoes_itself(mirror: str) -> None:
    for approach in ("pure-rl", "rates"):
        cfg = LowLevelEnvConfig(approach=approach)
        v = np.random.default_rng(1).normal(size=(5, cfg.obs_dim)).astype(np.float32)
        om = observation_mirror(cfg, mirror)
        np.testing.assert_array_equal(om(om(v)), v)
        assert not np.array_equal(om(v), v)
