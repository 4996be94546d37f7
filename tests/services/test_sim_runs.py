import math

import pytest

from cfrl.errors import ConfigError, GainError
from cfrl.services.sim_runs import sim_helix, sim_step


def test_default_step_response_is_the_linear_altitude_loop_s():
    from physics_kit import crossing_metrics, linear_z_step

    from cfrl.control.gains import FIRMWARE_DEFAULTS as G
    from cfrl.model import DEFAULT_MODEL

    res = sim_step(axis="z", size=0.5, backend="numpy")
    s = res.summary
    lin = linear_z_step(G.kp_z, G.kd_z, DEFAULT_MODEL.mass)  # 0.56 s rise, 1.0 s settling, 0 %
    # thrust saturation at the start of the climb only slows it (measured 0.59 s): the linear
    # figures are lower bounds, within 10 % (rise) and 15 % (settling, measured 1.11 s)
    assert lin["rise_time_s"] <= s["rise_time_s"] <= 1.10 * lin["rise_time_s"]
    assert lin["settling_time_s"] <= s["settling_time_s"] <= 1.15 * lin["settling_time_s"]
    assert s["overshoot"] < 0.01 and s["peak"] == pytest.approx(1.0, abs=0.01)
    # python-control's step_info against the samples read by hand: one 2 ms tick
    tr = res.trace
    k = tr.t >= 1.0
    hand = crossing_metrics(tr.t[k] - 1.0, tr.pos[k, 2], 0.5, 1.0)
    assert s["rise_time_s"] == pytest.approx(hand["rise_time_s"], abs=0.0021)
    assert s["peak"] == pytest.approx(hand["peak"], abs=1e-9)


def test_helix_plot_written_and_the_summary_is_the_trace_s_error(tmp_path):
    out = tmp_path / "helix.png"
    res = sim_helix(backend="pybullet", plot=out)
    s = res.summary
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    err = res.trace.pos - res.trace.ref
    for i, a in enumerate("xyz"):  # RMS and max by hand from the flown trace
        assert s["rmse_m"][a] == pytest.approx(math.sqrt(float((err[:, i] ** 2).mean())), rel=1e-12)
        assert s["max_error_m"][a] == pytest.approx(float(abs(err[:, i]).max()), rel=1e-12)
    # and the flight is the firmware-gain helix of bench/results/sim_quality.json, to half
    # the 0.1 mm docs/benchmarks.md shows it with
    import json
    from pathlib import Path

    ref = json.loads((Path(__file__).resolve().parents[2] / "bench" / "results" / "sim_quality.json")
                     .read_text())["mellinger_firmware"]["pybullet"]["rmse_m"]
    for a in "xyz":
        assert s["rmse_m"][a] == pytest.approx(ref[a], abs=5e-5)


def test_bad_input_is_refused(tmp_path):
    with pytest.raises(ConfigError):
        sim_step(axis="w")
    bad = tmp_path / "bad.json"
    bad.write_text('{"ctrlMel.kp_xy": -1}')
    with pytest.raises(GainError, match=r"ctrlMel.kp_xy = -1 is out of bounds; allowed range \[0, 5\]"):
        sim_helix(gains=str(bad))
