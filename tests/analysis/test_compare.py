"""compare-logs' analysis: windows from events, errors against each flight's own reference."""

from __future__ import annotations

import numpy as np
import pytest

from cfrl.analysis.compare import FlightSeries, compare, infer_kind, judge
from cfrl.analysis.metrics import step_response
from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.control.trajectories import Helix, Hover, Step
from cfrl.errors import ConfigError, LogFileError
from cfrl.sim.closed_loop import fly

T0 = 1_700_000_000.0


def _series(label: str, traj, pos_fn=None, t_end: float | None = None, events: bool = True,
            hint: str | None = None, lead_s: float = 1.0) -> FlightSeries:
    """A flight at 100 Hz with lead_s of takeoff before the trajectory and 1 s of landing after."""
    t = np.arange(-lead_s, traj.duration + 1.0, 0.01)
    ref = traj.sample(np.clip(t, 0, traj.duration))[0]
    pos = ref.copy() if pos_fn is None else pos_fn(t, ref)
    ev = [(T0 - lead_s, "takeoff"), (T0, "trajectory_start"), (T0 + traj.duration, "trajectory_end"),
          (T0 + traj.duration + 1.0, "landed")] if events else []
    keep = slice(None) if t_end is None else t <= t_end
    if t_end is not None:  # a log cut short has none of the later events either
        ev = [e for e in ev if e[0] <= T0 + t_end]
    return FlightSeries(label=label, t=T0 + t[keep], pos=pos[keep], ref_t=T0 + t[keep], ref_pos=ref[keep],
                        events=ev, kind_hint=hint)


def test_a_constant_offset_is_the_rmse_and_the_max_error() -> None:
    r = judge(_series("off", Helix(), lambda t, ref: ref + [0.01, -0.02, 0.0]))
    assert r.tracking.rmse_m == pytest.approx({"x": 0.01, "y": 0.02, "z": 0.0}, abs=1e-12)
    assert r.tracking.max_error_m["y"] == pytest.approx(0.02, abs=1e-12)
    assert r.kind == "helix" and r.t[0] == pytest.approx(0.0)
    assert r.duration_s == pytest.approx(10.0, abs=0.011)


def test_only_the_window_between_trajectory_start_and_end_counts() -> None:
    # A 0.5 m error during takeoff and landing, none on the trajectory.
    def bad_outside(t, ref):  # half a sample clear of the window edges, so rounding cannot matter
        return ref + np.where(((t < -0.005) | (t > 10.005))[:, None], 0.5, 0.0)

    r = judge(_series("w", Helix(), bad_outside))
    assert r.tracking.rmse_3d_m == pytest.approx(0.0, abs=1e-12)
    assert r.window == (T0, T0 + 10.0)


def test_without_events_it_falls_back_and_says_so() -> None:
    r = judge(_series("noev", Helix(), events=False, lead_s=0.0))
    assert r.tracking.rmse_3d_m == pytest.approx(0.0, abs=1e-12)
    assert any("no trajectory_start" in w for w in r.warnings)
    assert any("no trajectory_end" in w for w in r.warnings)


def test_a_log_cut_short_is_judged_up_to_its_last_sample() -> None:
    r = judge(_series("cut", Helix(), lambda t, ref: ref + 0.01, t_end=4.0))
    assert r.duration_s == pytest.approx(4.0, abs=0.011)
    assert any("judged to the last sample, 4.0 s" in w for w in r.warnings)
    assert r.tracking.rmse_m["x"] == pytest.approx(0.01)


def test_reference_kinds_are_inferred() -> None:
    assert infer_kind(Helix().sample(np.linspace(0, 10, 500))[0]) == "helix"
    assert infer_kind(Step().sample(np.linspace(0, 4, 400))[0]) == "step"
    assert infer_kind(Hover().sample(np.linspace(0, 4, 400))[0]) == "hover"
    assert judge(_series("c", Step(), hint="circle")).kind == "helix"  # the log's name wins


def test_step_metrics_are_python_controls_on_the_step_part() -> None:
    step = Step(start=(0.0, 0.0, 0.5), axis=2, size=0.5, t_step=1.0, duration=5.0)
    trace = fly(step, gains=FIRMWARE_DEFAULTS)
    k = np.arange(0, len(trace.t), 5)  # as logged, 100 Hz
    f = FlightSeries("step", T0 + trace.t[k], trace.pos[k], T0 + trace.t[k], trace.ref[k],
                     [(T0, "trajectory_start"), (T0 + trace.t[k[-1]], "trajectory_end")])
    r = judge(f)
    assert r.kind == "step" and r.step_axis == "z" and r.step_size_m == pytest.approx(0.5)
    after = trace.t[k] >= 1.0
    direct = step_response(trace.t[k][after] - 1.0, trace.pos[k][after, 2], 0.5, 1.0)
    # Same numbers; host times near 1.7e9 s carry 0.24 us of float resolution.
    for name, v in direct.to_dict().items():
        assert getattr(r.step, name) == pytest.approx(v, abs=1e-6), name
    assert 0 < r.step.rise_time_s < 2.0


def test_step_requested_on_a_helix_is_refused_and_hover_gets_hold_error() -> None:
    with pytest.raises(ConfigError, match="no step to measure"):
        judge(_series("h", Hover()), "step")
    r = judge(_series("h", Hover(), lambda t, ref: ref + [0.03, 0.04, 0.0]))
    assert r.kind == "hover" and r.hold is not None
    assert r.hold.mean_m == pytest.approx(0.05) and r.hold.max_m == pytest.approx(0.05)
    with pytest.raises(ConfigError, match="reference must be one of"):
        judge(_series("h", Hover()), "circle")


def test_no_reference_or_no_samples_in_the_window_are_log_errors() -> None:
    f = _series("x", Helix())
    with pytest.raises(LogFileError, match="no reference trajectory"):
        judge(FlightSeries("x", f.t, f.pos, f.t[:0], f.pos[:0], f.events))
    late = FlightSeries("late", f.t[-5:], f.pos[-5:], f.ref_t, f.ref_pos, f.events)
    with pytest.raises(LogFileError, match="fewer than two state samples"):
        judge(late)


def test_ranking_and_best_per_row_follow_the_errors() -> None:
    good = _series("good", Helix(), lambda t, ref: ref + [0.001, 0.002, 0.010])
    bad = _series("bad", Helix(), lambda t, ref: ref + [0.010, 0.020, 0.005])
    comp = compare([bad, good])
    assert comp.ranking == [1, 0]
    rows = {r.key: r for r in comp.rows()}
    assert rows["rmse_x"].best == 1 and rows["rmse_y"].best == 1 and rows["rmse_3d"].best == 1
    assert rows["rmse_z"].best == 0  # the worse flight overall is better on z, and is marked so
    assert rows["duration"].best is None
    assert "rise_time" not in rows and "hold_mean" not in rows


def test_detuned_gains_rank_below_the_defaults_in_simulation() -> None:
    detuned = FIRMWARE_DEFAULTS.replace(kp_xy=0.15, kd_xy=0.05)
    series = []
    for label, g in (("detuned", detuned), ("default", FIRMWARE_DEFAULTS)):
        tr = fly(Helix(), gains=g)
        series.append(FlightSeries(label, T0 + tr.t, tr.pos, T0 + tr.t, tr.ref,
                                   [(T0, "trajectory_start"), (T0 + tr.t[-1], "trajectory_end")]))
    comp = compare(series)
    assert [comp.results[i].label for i in comp.ranking] == ["default", "detuned"]
    d, g = comp.results[0].tracking, comp.results[1].tracking
    assert d.rmse_3d_m > 1.5 * g.rmse_3d_m  # visibly worse, not a tie broken by noise
    assert d.rmse_m["y"] > 2 * g.rmse_m["y"]
