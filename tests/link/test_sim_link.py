"""Real cflib against the in-process simulated Crazyflie (``sim://``)."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import simlink_kit as kit
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

pytestmark = pytest.mark.usefixtures("cflib_drivers")


@pytest.fixture(scope="module")
def eeprom(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("sim_link") / "eeprom.json"


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("toc_cache")


@pytest.fixture(scope="module")
def link(eeprom: Path, cache: Path, cflib_drivers: None) -> Iterator[tuple[SyncCrazyflie, float]]:
    """One connection shared by the non-destructive tests (the drone is landed between them)."""
    scf, took = kit.connect(f"sim://?deck=lighthouse&eeprom={eeprom}", cache)
    yield scf, took
    scf.close_link()


@pytest.fixture
def fresh(eeprom: Path, cache: Path) -> Iterator[SyncCrazyflie]:
    """A fresh drone for tests that lock it."""
    scf, _ = kit.connect(f"sim://?deck=lighthouse&eeprom={eeprom}", cache)
    yield scf
    scf.close_link()


@pytest.mark.timeout(30)
def test_connects_with_the_firmware_tocs(link) -> None:
    # how fast open_link returns is the host's speed: bench/link_loop.py records it
    scf, _ = link
    kit.check_toc(scf)
    assert scf.cf.param.get_value("deck.bcLighthouse4") == "1"
    assert scf.cf.param.get_value("deck.bcFlow2") == "0"


@pytest.mark.timeout(30)
def test_set_value_then_read_back(link) -> None:
    kit.check_set_value(link[0], "ctrlMel.kp_xy", 0.55)
    kit.check_set_value(link[0], "stabilizer.controller", 2)


@pytest.mark.timeout(30)
def test_log_block_at_100_hz_for_three_seconds(link) -> None:
    kit.check_log_rate(link[0])


@pytest.mark.timeout(40)
def test_high_level_takeoff_and_land(link) -> None:
    kit.check_takeoff_and_land(link[0])


@pytest.mark.timeout(40)
def test_position_setpoints_move_it(link) -> None:
    kit.check_position_setpoints(link[0])


@pytest.mark.timeout(40)
def test_motors_stop_two_seconds_after_setpoints_stop(fresh: SyncCrazyflie) -> None:
    kit.check_watchdog(fresh)


@pytest.mark.timeout(40)
@pytest.mark.parametrize("raw_localization", [False, True], ids=["supervisor", "localization"])
def test_emergency_stop(fresh: SyncCrazyflie, raw_localization: bool) -> None:
    kit.check_emergency_stop(fresh, raw_localization)


@pytest.mark.timeout(40)
def test_a_persisted_value_survives_a_restart(tmp_path: Path, cache: Path) -> None:
    uri = f"sim://?eeprom={tmp_path / 'e.json'}"
    scf, _ = kit.connect(uri, cache)
    scf.wait_for_params()
    scf.cf.param.set_value("ctrlMel.kd_z", 0.55)
    stored = threading.Event()
    scf.cf.param.persistent_store("ctrlMel.kd_z", lambda name, ok: ok and stored.set())
    assert stored.wait(5.0)
    scf.close_link()
    scf, _ = kit.connect(uri, cache)  # a fresh power-on
    scf.wait_for_params()
    assert float(scf.cf.param.get_value("ctrlMel.kd_z")) == pytest.approx(0.55, abs=1e-6)
    states = []
    got = threading.Event()
    scf.cf.param.persistent_get_state("ctrlMel.kd_z", lambda n, s: (states.append(s), got.set()))
    assert got.wait(5.0)
    assert states[0].is_stored and states[0].default_value == pytest.approx(0.4)
    scf.close_link()


@pytest.mark.timeout(30)
def test_lossy_link_loses_log_packets_but_never_requests(tmp_path: Path, cache: Path) -> None:
    scf, _ = kit.connect(f"sim://?loss=0.3&seed=4&eeprom={tmp_path / 'e.json'}", cache)
    kit.check_set_value(scf, "ctrlMel.kp_z", 1.3)
    log = kit.LogStream(scf.cf, ("stateEstimate.z",))
    assert log.wait_for(lambda d: True, timeout=5.0) is not None
    first = log.now_ms
    log.wait_ms(2000, timeout=10.0)
    got = len(log.between(first, first + 2000))
    stamps = [ts for ts, _, _ in log.samples]
    assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False))
    assert 0.6 * 200 < got < 0.8 * 200  # 30 % of 200 packets lost
    scf.close_link()


@pytest.mark.timeout(30)
def test_latency_delays_every_round_trip(tmp_path: Path, cache: Path) -> None:
    scf, _ = kit.connect(f"sim://?latency_ms=10&eeprom={tmp_path / 'e.json'}", cache)
    from cflib.crtp.crtpstack import CRTPPacket

    back = threading.Event()
    scf.cf.add_header_callback(lambda pk: pk.data[:4] == b"echo" and back.set(), 0xF, 0)
    t0 = time.monotonic()
    scf.cf.send_packet(CRTPPacket(0xF0, b"echo"))
    assert back.wait(5.0)
    assert time.monotonic() - t0 >= 0.02  # 10 ms each way
    scf.close_link()


@pytest.mark.timeout(30)
def test_dropped_link_is_reported_lost_not_hung(tmp_path: Path, cache: Path) -> None:
    scf, _ = kit.connect(f"sim://?drop_after_s=1.0&eeprom={tmp_path / 'e.json'}", cache)
    lost = threading.Event()
    scf.cf.connection_lost.add_callback(lambda uri, msg: lost.set())
    assert lost.wait(10.0)
    assert not scf.is_link_open()
    # a link that drops before the connection is set up fails the connection
    cf = Crazyflie(rw_cache=None)
    early = SyncCrazyflie(f"sim://?drop_after_s=0.001&eeprom={tmp_path / 'e.json'}", cf=cf)
    t0 = time.monotonic()
    with pytest.raises(Exception, match="Too many packets lost"):
        early.open_link()
    assert time.monotonic() - t0 < 10.0


@pytest.mark.timeout(30)
def test_bad_uri_option_fails_the_connection_with_its_message(cflib_drivers: None) -> None:
    with pytest.raises(Exception, match="unknown sim:// option 'colour'"):
        SyncCrazyflie("sim://?colour=red", cf=Crazyflie(rw_cache=None)).open_link()


@pytest.mark.timeout(30)
def test_estimator_converges_after_a_reset_as_cflib_examples_test_it(link) -> None:
    scf = link[0]
    scf.wait_for_params()
    log = kit.LogStream(scf.cf, ("kalman.varPX", "kalman.varPY", "kalman.varPZ"), period_ms=100)
    log.wait_for(lambda d: True, timeout=5.0)
    scf.cf.param.set_value("kalman.resetEstimation", 1)
    time.sleep(0.1)
    scf.cf.param.set_value("kalman.resetEstimation", 0)
    reset = log.wait_for(lambda d: d["kalman.varPX"] > 0.5, timeout=5.0)
    assert reset is not None  # the variances jump up at the reset ...
    history: list[tuple[int, dict]] = []
    converged = None
    deadline = time.monotonic() + 15.0
    while converged is None and time.monotonic() < deadline:
        got = log.wait_for(lambda d: True, timeout=5.0, after_ms=history[-1][0] if history else
                           reset[0])
        assert got is not None
        history.append(got)
        last = history[-10:]
        if len(last) == 10 and all(
                max(d[k] for _, d in last) - min(d[k] for _, d in last) < 0.001
                for k in ("kalman.varPX", "kalman.varPY", "kalman.varPZ")):
            converged = got[0]
    log.stop()
    assert converged is not None and converged - reset[0] <= 3000  # ... and settle


def test_the_driver_is_cflib_shaped() -> None:
    from cflib.crtp.exceptions import WrongUriType

    from cfrl.link import SimDriver

    driver = SimDriver()  # constructible with no arguments, as cflib needs
    with pytest.raises(WrongUriType):
        driver.connect("udp://127.0.0.1:19850", None, None)
    assert driver.get_name() == "sim" and driver.scan_interface()[0][0] == "sim://"
