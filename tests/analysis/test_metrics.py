import math

import numpy as np
import pytest

from cfrl.analysis.metrics import step_response, tracking


def test_tracking_per_axis():
    ref = np.zeros((4, 3))
    pos = np.array([[0.1, 0, 0], [-0.1, 0, 0], [0.1, 0.2, 0], [-0.1, 0, 0]])
    m = tracking(pos, ref)
    assert m.rmse_m["x"] == pytest.approx(0.1) and m.max_error_m["y"] == pytest.approx(0.2)
    assert m.rmse_m["z"] == 0.0


def test_step_response_of_a_second_order_system():
    # ζ = 0.5, ωn = 4: overshoot exp(-πζ/√(1-ζ²)) = 16.3 %
    t = np.linspace(0, 6, 6001)
    zeta, wn = 0.5, 4.0
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    m = step_response(t, 0.5 + 0.5 * y, 0.5, 1.0)
    assert m.overshoot == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-3)
    assert m.peak == pytest.approx(1 + m.overshoot, rel=1e-6)
    assert 0.2 < m.rise_time_s < 0.6 and m.settling_time_s > m.rise_time_s


def test_step_response_that_never_arrives_has_no_rise_time():
    t = np.linspace(0, 2, 201)
    m = step_response(t, 0.5 + 0.3 * (1 - np.exp(-t)), 0.5, 1.0)
    assert math.isnan(m.rise_time_s) and math.isnan(m.settling_time_s)
    assert m.overshoot == 0.0 and m.peak < 1.0
