import math

import numpy as np
import pytest

from cfrl.control.trajectories import Circle, Helix, Hover, Step


def test_helix_matches_the_report_and_has_constant_speed():
    h = Helix()
    assert (h.radius, h.height, h.turns) == (0.3, 0.5, 1.0)
    t = np.linspace(0.0, h.duration, 101)
    p, v, a = h.sample(t)
    assert p[0] == pytest.approx([0.3, 0.0, 0.5])
    assert p[-1] == pytest.approx([0.3, 0.0, 1.0], abs=1e-9)
    speed = np.linalg.norm(v, axis=1)
    assert np.allclose(speed, h.speed)
    assert h.speed == pytest.approx(math.hypot(2 * math.pi * 0.3, 0.5) / 10.0)
    # velocity and acceleration are the derivatives of position
    dt = 1e-6
    p1, _, _ = h.sample(3.0 + dt)
    p0, v0, a0 = h.sample(3.0)
    assert (p1 - p0) / dt == pytest.approx(v0, rel=1e-4)
    _, v1, _ = h.sample(3.0 + dt)
    assert (v1 - v0) / dt == pytest.approx(a0, rel=1e-4, abs=1e-6)


def test_helix_at_speed():
    h = Helix.at_speed(0.25)
    assert h.speed == pytest.approx(0.25)


def test_circle_stays_level_and_step_jumps_at_t_step():
    p, _, _ = Circle().sample(np.linspace(0, 8, 50))
    assert np.allclose(p[:, 2], 0.5)
    s = Step(start=(0, 0, 0.5), axis=2, size=0.5, t_step=1.0)
    assert s.sample(0.99)[0][2] == 0.5 and s.sample(1.0)[0][2] == 1.0
    assert Hover((1, 2, 3)).sample(5.0)[0].tolist() == [1, 2, 3]
