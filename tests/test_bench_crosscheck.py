"""bench/crosscheck_common.compare_outputs: the figures the firmware cross-checks report, on
output tables written by hand (the cross-checks themselves need a firmware checkout and gcc)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from crosscheck_common import Row, Tolerance, compare_outputs  # noqa: E402


def _rows(kinds: list[str]) -> list[Row]:
    return [Row(tick=i, kind=k, sp=None, pos=(0, 0, 0), vel=(0, 0, 0), quat=(0, 0, 0, 1),  # type: ignore[arg-type]
                gyro=(0, 0, 0)) for i, k in enumerate(kinds)]


def test_tolerances_counts_and_first_mismatch():
    tol = Tolerance(torque=1.0, thrust_rel=1e-5, motor=2.0, thrust_scale=36000.0, torque_limit=32000.0)
    c = np.array([[36000.0, 10, -5, 0, 30000, 30000, 30000, 30000],
                  [100.0, 32000, 0, 0, 0, 0, 0, 0],          # thrust near 0: relative to the scale
                  [50000.0, 0, 0, 0, 40000, 40000, 40000, 40000],
                  [0.0, 0, 0, 0, 0, 0, 0, 0]])
    py = c.copy()
    py[0, 1] += 1.0            # one int16 unit: within tolerance
    py[1, 0] += 0.3            # 0.3 / 36000 = 8.3e-6: within
    py[2, 0] += 1.0            # 1 / 50000 = 2e-5: over
    py[3, 5] += 3.0            # 3 PWM counts on m2: over
    r = compare_outputs(_rows(["a", "b", "a", "b"]), py, c, tol)
    assert r["ticks"] == 4 and r["ticks_over_tolerance"] == 2
    assert r["max_torque_diff"] == 1.0 and r["ticks_torque_diff_nonzero"] == 1
    assert r["max_rel_thrust_diff"] == 2e-5 and r["max_abs_thrust_diff_pwm"] == 1.0
    assert r["max_motor_diff"] == 3.0 and r["ticks_thrust_positive"] == 3
    assert r["ticks_torque_saturated"] == 1
    assert r["by_kind"] == {"a": {"ticks": 2, "over_tolerance": 1}, "b": {"ticks": 2, "over_tolerance": 1}}
    assert r["first_mismatch"]["tick"] == 2 and r["first_mismatch"]["c"] == c[2].tolist()
    assert "first_mismatch" not in compare_outputs(_rows(["a"]), c[:1], c[:1], tol)
