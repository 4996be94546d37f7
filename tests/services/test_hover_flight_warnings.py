"""``cfrl hover`` says when a policy flies a simulated airframe other than its own."""

from __future__ import annotations

from cfrl.services.hover_flight import _airframe_warnings

TRAINED = {"sim_model": {"name": "nanobench-cf21-id"}}


def test_a_policy_on_another_simulated_airframe_is_warned_about():
    (w,) = _airframe_warnings(TRAINED, "sim://?deck=flow")
    assert "nanobench-cf21-id" in w and "cf2x" in w
    assert _airframe_warnings(TRAINED, "sim://?deck=flow&model=nanobench-cf21-id") == []
    # a policy trained on the report's CF2X (no sim_model) on the default simulated drone
    assert _airframe_warnings({}, "sim://") == []
    (w,) = _airframe_warnings({}, "sim://?model=nanobench-cf21-id")
    assert "cf2x" in w
    # a real drone's airframe is not known to cfrl
    assert _airframe_warnings(TRAINED, "radio://0/80/2M/E7E7E7E7E7") == []
