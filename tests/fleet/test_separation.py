"""The pre-flight separation check's geometry (:mod:`cfrl.fleet.separation`), worked by hand."""

from __future__ import annotations

from dataclasses import replace

import pytest

from cfrl.control.trajectories import Helix, Hover, Step
from cfrl.fleet.separation import closest_planned, conflicts, planned_path

HELIX = Helix(radius=0.3, z0=0.5, height=0.5, turns=1.0, duration=10.0)


def _helix_at(name: str, x: float, y: float, helix: Helix = HELIX):  # noqa: ANN202
    return planned_path(name, (x, y, 0.0), replace(helix, center=(x, y)), helix.duration)


def test_the_same_helix_flown_together_keeps_the_drones_as_far_apart_as_they_stand() -> None:
    a, b = _helix_at("a", 0.0, 0.0), _helix_at("b", 0.0, 1.0)
    # the start of a helix is centre + (r, 0): a holds (0.3, 0, 0.5), b climbs at (0, 1)
    assert closest_planned([a, b]) == pytest.approx(1.0, abs=1e-9)
    assert conflicts([a, b], 0.251) == []


def test_a_start_beside_another_drones_climb_is_a_take_off_conflict() -> None:
    # a 0.5 m grid: a's helix starts at (0.3, 0, 0.5), b climbs straight up at (0.5, 0): 0.2 m
    grid = [_helix_at(n, x, y) for n, x, y in (("a", 0, 0), ("b", 0.5, 0), ("c", 0, 0.5), ("d", 0.5, 0.5))]
    found = conflicts(grid, 0.251)
    assert [(c.a, c.b) for c in found] == [("a", "b"), ("c", "d")]
    assert all(c.distance_m == pytest.approx(0.2, abs=1e-9) for c in found)
    assert all(c.where == "taking off to the trajectory's start" for c in found)
    # a 0.2 m helix starts 0.3 m from b's climb; standing and flying together they are 0.5 m apart
    narrow = [_helix_at(n, x, y, replace(HELIX, radius=0.2)) for n, x, y in
              (("a", 0, 0), ("b", 0.5, 0), ("c", 0, 0.5), ("d", 0.5, 0.5))]
    assert conflicts(narrow, 0.251) == []
    assert closest_planned(narrow) == pytest.approx(0.3, abs=1e-9)
    assert conflicts(grid, 0.0) == []  # 0: not checked


def test_standing_closer_is_named_before_anything_else() -> None:
    found = conflicts([_helix_at("a", 0, 0), _helix_at("b", 0.1, 0)], 0.251, "helix")
    assert len(found) == 1 and found[0].where == "standing at their initial positions"
    assert found[0].distance_m == pytest.approx(0.1)


def test_drones_are_compared_at_the_same_time_into_the_trajectory() -> None:
    # two steps of different sizes from points 0.5 m apart along x: a steps +0.4 in x at 1 s,
    # b stays; after the step they are 0.1 m apart, 1.00 s in
    a = planned_path("a", (0, 0, 0), Step(start=(0, 0, 0.5), axis=0, size=0.4, t_step=1.0, duration=2.0), 2.0)
    b = planned_path("b", (0.5, 0, 0), Hover(point=(0.5, 0, 0.5), duration=2.0), 2.0)
    (c,) = conflicts([a, b], 0.251, "step")
    assert c.where == "at 1.00 s into the step" and c.distance_m == pytest.approx(0.1)


def test_a_descent_past_where_another_drone_holds_its_end_is_a_landing_conflict() -> None:
    # a hovers at (0, 0, 1) and lands straight down; b steps from (0.6, 0, 0.4) to (0.1, 0, 0.4)
    # and holds there: 0.61 m from a at the end, but 0.1 m from a's descent
    a = planned_path("a", (0, 0, 0), Hover(point=(0, 0, 1.0), duration=3.0), 3.0)
    b = planned_path("b", (0.6, 0, 0), Step(start=(0.6, 0, 0.4), axis=0, size=-0.5, t_step=1.0,
                                            duration=3.0), 3.0)
    (c,) = conflicts([a, b], 0.251, "step")
    assert c.where == "landing after the step" and c.distance_m == pytest.approx(0.1, abs=1e-9)
