"""The take-off hover measurement's recipe refuses what it cannot measure with."""

from __future__ import annotations

import pytest

from cfrl.errors import ConfigError
from cfrl.flight.lowlevel_loop import MEASURE, HoverMeasure


def test_the_flights_recipe_is_the_mean_after_a_settle() -> None:
    # bench/hover_measure.json: a 1 s settle and the mean of 3 s (0.6 s median: 0/5 within 5 cm)
    assert (MEASURE.settle_s, MEASURE.window_s, MEASURE.statistic) == (1.0, 3.0, "mean")


@pytest.mark.parametrize("kw", [{"statistic": "mode"}, {"statistic": "Mean"}, {"settle_s": -1.0},
                                {"settle_s": float("nan")}, {"window_s": 0.05},
                                {"window_s": float("inf")}])
def test_a_recipe_that_cannot_measure_is_refused(kw: dict) -> None:
    with pytest.raises(ConfigError):
        HoverMeasure(**kw)
