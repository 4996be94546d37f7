"""``cfrl sim calibrate`` warns when the allowed range may have cut a fit short: a fitted value
at a bound, or its uncertainty interval reaching one (issue 24: drag 2.906 with its interval up
to the 3.0 bound gave no warning)."""

from __future__ import annotations

import pytest

from cfrl.errors import ConfigError
from cfrl.sim.calibrate import MAX_POINTS, MIN_POINTS, check_grid, range_warnings

SPAN = {"drag_scale": (0.0, 3.0), "thrust_map_scale": (0.5, 1.3)}


def test_an_interval_that_reaches_the_upper_bound_warns_naming_it():
    w = range_warnings({"drag_scale": 2.906}, {"drag_scale": (2.7, 3.0)}, SPAN)
    assert w == ["drag_scale = 2.906: its uncertainty interval [2.7, 3] reaches the upper bound 3 of "
                 "its range [0, 3]: the best fit may lie beyond it"]


def test_an_interval_that_reaches_the_lower_bound_warns_naming_it():
    # touching within rounding counts, as does an interval beyond a bound
    for ilo in (0.5, 0.5 + 1e-12, 0.45):
        w = range_warnings({"thrust_map_scale": 0.62}, {"thrust_map_scale": (ilo, 0.7)}, SPAN)
        assert len(w) == 1
        assert w[0].startswith(f"thrust_map_scale = 0.62: its uncertainty interval [{ilo:g}, 0.7]")
        assert "reaches the lower bound 0.5 of its range [0.5, 1.3]" in w[0]


def test_an_interval_inside_its_range_does_not_warn():
    assert range_warnings({"drag_scale": 2.906, "thrust_map_scale": 0.8},
                          {"drag_scale": (2.7, 2.99), "thrust_map_scale": (0.51, 1.29)}, SPAN) == []


def test_a_value_at_a_bound_warns_as_before_once_per_bound():
    w = range_warnings({"drag_scale": 3.0}, {"drag_scale": (2.8, 3.0)}, SPAN)
    assert w == ["drag_scale = 3 is at the upper end of its range [0, 3]: the best fit may lie beyond it"]
    # a flat objective: the value at one bound, its interval across the whole range
    w = range_warnings({"drag_scale": 0.0}, {"drag_scale": (0.0, 3.0)}, SPAN)
    assert w == ["drag_scale = 0 is at the lower end of its range [0, 3]: the best fit may lie beyond it",
                 "drag_scale = 0: its uncertainty interval [0, 3] reaches the upper bound 3 of its range "
                 "[0, 3]: the best fit may lie beyond it"]


def test_a_narrowed_range_is_the_bound_that_counts():
    span = {"drag_scale": (1.0, 2.0)}
    assert range_warnings({"drag_scale": 1.5}, {"drag_scale": (1.2, 1.8)}, span) == []
    w = range_warnings({"drag_scale": 1.5}, {"drag_scale": (1.2, 2.0)}, span)
    assert len(w) == 1 and "reaches the upper bound 2 of its range [1, 2]" in w[0]


def test_the_grid_bounds():
    assert (MIN_POINTS, MAX_POINTS) == (4, 64)
    check_grid(1, MIN_POINTS)
    check_grid(1, MAX_POINTS)
    for rounds, points in ((1, MIN_POINTS - 1), (1, MAX_POINTS + 1), (1, 100000), (0, 5)):
        with pytest.raises(ConfigError):
            check_grid(rounds, points)
