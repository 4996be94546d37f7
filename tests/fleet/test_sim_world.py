"""Simulated drones of a fleet: where each starts, what its estimator believes there, and the shared
world's closest approach (``sim://?start=x,y&world=NAME``, :mod:`cfrl.sim.world`).

The firmware-level tests run the simulated firmware tick by tick (its own clock, no wall time);
the cflib test opens ``sim://`` links as a fleet file's URIs would be opened."""

from __future__ import annotations

import math
import struct
import uuid
from collections.abc import Iterator

import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.firmware import Firmware
from cfrl.firmware.options import SimOptions, parse_uri
from cfrl.sim import world as worlds
from cfrl.sim.world import World

HL_TAKEOFF = bytes([(8 << 4) | 0]) + struct.pack("<BBff?f", 7, 0, 0.5, 0.0, True, 2.0)
"""The high-level commander's TAKEOFF_2 to 0.5 m in 2 s, as cflib sends it."""


def _fw(uri: str, member: object = None) -> Firmware:
    return Firmware(parse_uri(uri, check_files=False), lambda *_: None, world_member=member)  # type: ignore[arg-type]


@pytest.fixture
def world_name() -> Iterator[str]:
    name = f"test-{uuid.uuid4().hex[:8]}"
    yield name
    worlds.forget(name)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("backend", ["numpy", "pybullet"])
def test_the_body_starts_where_asked_and_each_deck_estimates_as_a_real_one(backend: str) -> None:
    start = (0.7, -1.2)
    for deck in ("lighthouse", "flow"):
        fw = _fw(f"sim://?deck={deck}&backend={backend}&start={start[0]},{start[1]}")
        try:
            assert fw.truth_pos[:2] == pytest.approx(list(start), abs=1e-12)
            fw.advance(500)  # on the floor: the estimator settles
            est = fw.estimator.est.pos
            # the Lighthouse deck measures world positions; the Flow deck's Kalman filter
            # starts at 0,0 wherever the drone stands
            seen = list(start) if deck == "lighthouse" else [0.0, 0.0]
            assert est[:2] == pytest.approx(seen, abs=0.01), (deck, est)
            fw.post(HL_TAKEOFF, None)
            fw.advance(4000)
            truth, est = fw.truth_pos, fw.estimator.est.pos
            # the take-off goes straight up from the start, in either frame
            assert truth[2] == pytest.approx(0.5, abs=0.08), (deck, truth)
            assert math.dist(truth[:2], start) < 0.05, (deck, truth)
            assert math.dist(est[:2], seen) < 0.05, (deck, est)
        finally:
            fw.close()


def test_start_defaults_to_the_origin_and_bad_starts_are_refused() -> None:
    assert parse_uri("sim://", check_files=False).start == (0.0, 0.0)
    assert parse_uri("sim://?start=-0.5,2", check_files=False).start == (-0.5, 2.0)
    for text in ("1", "1,2,3", "a,b", "nan,0", "1e9,0"):
        with pytest.raises(ConfigError, match="start"):
            parse_uri(f"sim://?start={text}", check_files=False)
    with pytest.raises(ConfigError, match="world"):
        SimOptions(world="no spaces")


def test_the_closest_approach_is_the_least_distance_between_any_two_drones() -> None:
    w = World("hand")
    a, b, c = w.join("a"), w.join("b"), w.join("c")
    a.place((0.0, 0.0, 0.0))
    assert w.closest.distance_m == math.inf  # one drone: no pair yet
    b.place((1.0, 0.0, 0.0), onboard_ms=3)
    c.place((0.6, 0.8, 0.0), onboard_ms=5)
    # |ab| = 1, |ac| = 1, |bc| = sqrt(0.4² + 0.8²)
    assert w.closest.distance_m == pytest.approx(math.sqrt(0.16 + 0.64), abs=1e-12)
    assert set(w.closest.pair) == {"b", "c"} and w.closest.onboard_ms == 5
    a.update(9, (0.5, 0.2, 0.3))  # |ab| = sqrt(0.25 + 0.04 + 0.09), |ac| = sqrt(0.01 + 0.36 + 0.09)
    assert w.closest.distance_m == pytest.approx(math.sqrt(0.38), abs=1e-12)
    assert w.closest.pair == ("a", "b") and w.closest.onboard_ms == 9
    c.leave()
    b.update(10, (0.6, 0.8, 0.0))  # onto c's last place: c is powered off, nothing to meet
    assert w.closest.distance_m == pytest.approx(math.sqrt(0.38), abs=1e-12)
    a.update(11, (2.0, 0.0, 0.0))  # moving apart never raises the least distance seen
    assert w.closest.pair == ("a", "b") and w.closest.distance_m == pytest.approx(math.sqrt(0.38))
    # a second drone under a name in use gets its own place
    assert w.join("a").name == "a#2" and w.join("c") is c
    report = w.report()
    assert report["closest"]["distance_m"] == pytest.approx(math.sqrt(0.38), abs=1e-6)
    assert [d["name"] for d in report["drones"]] == ["a", "b", "c", "a#2"]


@pytest.mark.timeout(60)
def test_two_firmwares_report_their_truth_to_one_world(world_name: str) -> None:
    w = worlds.world(world_name)
    assert worlds.world(world_name) is w  # found by name in this process
    one = _fw(f"sim://?deck=lighthouse&backend=numpy&world={world_name}", w.join("one"))
    two = _fw(f"sim://?deck=lighthouse&backend=numpy&start=0.3,0.4&world={world_name}", w.join("two"))
    try:
        # both on the floor, at the same height: 0.5 m apart (3-4-5)
        assert w.closest.distance_m == pytest.approx(0.5, abs=1e-9)
        one.advance(500)  # the estimator settles before the take-off
        two.advance(500)
        one.post(HL_TAKEOFF, None)
        for _ in range(40):  # 4 s, the two clocks advanced in 100 ms turns
            one.advance(100)
            two.advance(100)
        assert one.truth_pos[2] == pytest.approx(0.5, abs=0.08)
        # drone one rose straight up: the least distance was on the floor, and the steps counted
        assert w.closest.distance_m == pytest.approx(0.5, abs=2e-3)
        report = w.report()
        # placed at power-on, then a 2 ms physics step from tick 2 on: 1 + 4499 // 2 reports
        assert [d["steps"] for d in report["drones"]] == [2250, 2250]
        assert report["drones"][0]["position_m"][2] == pytest.approx(one.truth_pos[2], abs=1e-6)
    finally:
        one.close()
        two.close()
    assert not any(d["active"] for d in w.report()["drones"])


@pytest.fixture
def cflib_drivers() -> None:
    """cflib's drivers and cfrl's ``sim://`` (as tests/link/conftest.py)."""
    import cflib.crtp
    from cflib.crtp.udpdriver import UdpDriver

    from cfrl.link import register

    if UdpDriver not in cflib.crtp.CLASSES:
        cflib.crtp.init_drivers()
    register()


@pytest.mark.timeout(120)
@pytest.mark.usefixtures("cflib_drivers")
def test_sim_links_of_one_world_are_an_in_process_fleet(world_name: str, tmp_path) -> None:  # noqa: ANN001
    from cflib.crazyflie.log import LogConfig
    from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
    from cflib.crazyflie.syncLogger import SyncLogger

    uris = [f"sim://?deck=lighthouse&backend=numpy&seed={i}&start={x},{y}&world={world_name}"
            f"&eeprom={tmp_path / f'e{i}.json'}" for i, (x, y) in enumerate([(0.0, 0.0), (0.6, 0.8)])]
    seen = []
    with SyncCrazyflie(uris[0]) as one, SyncCrazyflie(uris[1]) as two:
        for scf in (one, two):
            lc = LogConfig("est", period_in_ms=100)
            lc.add_variable("stateEstimate.x", "float")
            lc.add_variable("stateEstimate.y", "float")
            with SyncLogger(scf, lc) as logger:
                for n, (_, data, _) in enumerate(logger):
                    if n == 5:
                        seen.append((data["stateEstimate.x"], data["stateEstimate.y"]))
                        break
        report = worlds.world(world_name).report()
    assert seen[0] == pytest.approx((0.0, 0.0), abs=0.01) and seen[1] == pytest.approx((0.6, 0.8), abs=0.01)
    assert report["closest"]["distance_m"] == pytest.approx(1.0, abs=1e-3)
    assert set(report["closest"]["pair"]) == set(uris)
    rows = report["drones"]
    assert [r["name"] for r in rows] == uris and all(r["active"] for r in rows)
    assert all(r["realtime"] is not None and "late_ms" in r["realtime"] for r in rows)


@pytest.mark.timeout(180)
@pytest.mark.usefixtures("cflib_drivers")
def test_a_fleet_file_of_sim_uris_is_a_fleet_without_a_server(world_name: str, tmp_path,  # noqa: ANN001
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    from pathlib import Path

    from cfrl.services.fleet import fleet_status

    monkeypatch.setenv("CFRL_POLICIES", str(Path(__file__).resolve().parents[2] / "policies"))
    places = [(0.0, 0.0), (0.0, 0.7)]
    robots = "".join(
        f"  cf{i + 1}:\n    uri: \"sim://?deck=lighthouse&backend=numpy&seed={i}&start={x},{y}"
        f"&world={world_name}&eeprom={tmp_path / f'e{i}.json'}\"\n    initial_position: [{x}, {y}, 0.0]\n"
        for i, (x, y) in enumerate(places))
    path = tmp_path / "crazyflies.yaml"
    path.write_text(f"robots:\n{robots}")
    out = fleet_status(path)
    assert [(r["name"], r["ok"], r["gains"]) for r in out["drones"]] == [("cf1", True, "firmware"),
                                                                          ("cf2", True, "firmware")]
    report = worlds.world(world_name).report()
    # both drones were powered on at once, in one world, standing 0.7 m apart
    assert len(report["drones"]) == 2 and all(d["steps"] > 0 for d in report["drones"])
    assert report["closest"]["distance_m"] == pytest.approx(0.7, abs=1e-3)
    assert not any(d["active"] for d in report["drones"])  # the links closed: powered off


def test_a_world_spans_processes_through_shared_slots() -> None:
    from cfrl.sim.world import SharedPositions

    slots = SharedPositions(3)
    other = SharedPositions(3, slots.name)  # as a worker process attaches it
    try:
        names = ["cf1", "cf2", "cf3"]
        here, there = World("here"), World("there")
        here.add_slots(names, slots, {0, 2})
        there.add_slots(names, other, {1})
        a, c = here.join("cf1"), here.join("cf3")
        b = there.join("cf2")
        a.place((0.0, 0.0, 0.0))
        b.place((0.3, 0.4, 0.0), onboard_ms=2)  # sees cf1 through the shared slot: 0.5 m
        assert there.closest.distance_m == pytest.approx(0.5, abs=1e-12)
        assert there.closest.pair == ("cf2", "cf1")
        c.place((3.0, 0.0, 0.0))
        a.update(7, (0.3, 0.0, 0.0))  # 0.4 m from cf2, in the other world
        assert here.closest.distance_m == pytest.approx(0.4, abs=1e-12)
        assert here.closest.pair == ("cf1", "cf2") and here.closest.onboard_ms == 7
        b.leave()
        a.update(8, (0.3, 0.4, 0.0))  # onto cf2's last place: powered off, not compared
        assert here.closest.distance_m == pytest.approx(0.4, abs=1e-12)
        # each process reports its own drones
        assert [d["name"] for d in here.report()["drones"]] == ["cf1", "cf3"]
        assert [d["name"] for d in there.report()["drones"]] == ["cf2"]
    finally:
        other.close()
        slots.close()
        slots.unlink()
