import numpy as np
import pytest

from cfrl.control.ops import BATCH
from cfrl.control.power import power_distribution, pwm_to_rpm, thrust_to_pwm
from cfrl.model import DEFAULT_MODEL as M


def test_legacy_mixing_with_int16_halves():
    # r = trunc(1001/2) = 500, p = trunc(-3/2) = -1
    assert power_distribution(40000.0, 1001.0, -3.0, 10.0) == (39509.0, 39491.0, 40511.0, 40489.0)


def test_saturation_reduces_all_motors_by_the_excess():
    m = power_distribution(65000.0, 4000.0, 0.0, 0.0)
    assert max(m) == 65535.0
    assert m == (61535.0, 61535.0, 65535.0, 65535.0)


def test_floor_is_idle_thrust_zero():
    assert power_distribution(100.0, 4000.0, 0.0, 0.0)[:2] == (0.0, 0.0)


def test_batch_matches_scalar():
    t = np.array([40000.0, 65000.0, 100.0])
    r = np.array([1001.0, 4000.0, 4000.0])
    p = np.array([-3.0, 0.0, 0.0])
    y = np.array([10.0, 0.0, 0.0])
    out = np.stack(power_distribution(t, r, p, y, ops=BATCH), axis=-1)
    for i in range(3):
        assert tuple(out[i]) == power_distribution(t[i], r[i], p[i], y[i])


def test_pwm_rpm_map_and_inverse():
    assert pwm_to_rpm(np.array([0.0]), M)[0] == 0.0
    assert pwm_to_rpm(np.array([65535.0]), M)[0] == pytest.approx(0.2685 * 65535 + 4070.3)
    hover = thrust_to_pwm(M.mass * 9.81 / 4, M)
    assert pwm_to_rpm(np.array([hover]), M)[0] == pytest.approx(M.hover_rpm, rel=1e-9)
    assert M.hover_rpm == pytest.approx(14468, rel=2e-3)
