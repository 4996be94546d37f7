import math

import pytest

from cfrl.errors import ConfigError, GainError
from cfrl.services.sim_runs import sim_helix, sim_step


def test_default_step_response_has_finite_metrics():
    s = sim_step(axis="z", size=0.5, backend="numpy").summary
    assert math.isfinite(s["rise_time_s"]) and 0.1 < s["rise_time_s"] < 3.0
    assert math.isfinite(s["settling_time_s"]) and s["settling_time_s"] > s["rise_time_s"]
    assert 0.0 <= s["overshoot"] < 0.5
    assert s["peak"] == pytest.approx(1.0, abs=0.2)


def test_helix_plot_written(tmp_path):
    out = tmp_path / "helix.png"
    s = sim_helix(backend="pybullet", plot=out).summary
    assert out.stat().st_size > 10_000
    assert set(s["rmse_m"]) == {"x", "y", "z"} and set(s["max_error_m"]) == {"x", "y", "z"}


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ConfigError):
        sim_step(axis="w")
    bad = tmp_path / "bad.json"
    bad.write_text('{"ctrlMel.kp_xy": -1}')
    with pytest.raises(GainError, match=r"ctrlMel.kp_xy = -1 is out of bounds; allowed range \[0, 5\]"):
        sim_helix(gains=str(bad))
