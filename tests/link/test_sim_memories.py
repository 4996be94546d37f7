"""The memory subsystem (CRTP port 4) through real cflib: cflib's own memory classes parse
what the simulated drone serves, so a format that differs from the firmware's fails here."""

from __future__ import annotations

import struct
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
import simlink_kit as kit
from cflib.crazyflie.mem import (
    CompressedSegment,
    CompressedStart,
    LighthouseBsCalibration,
    LighthouseBsGeometry,
    LighthouseMemHelper,
    MemoryElement,
    Poly4D,
)
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.utils.callbacks import Syncer

pytestmark = pytest.mark.usefixtures("cflib_drivers")


@pytest.fixture
def eeprom(tmp_path: Path) -> Path:
    return tmp_path / "eeprom.json"


def _open(deck: str, eeprom: Path) -> SyncCrazyflie:
    return kit.connect(f"sim://?deck={deck}&eeprom={eeprom}")[0]


@pytest.fixture
def lh(eeprom: Path) -> Iterator[SyncCrazyflie]:
    scf = _open("lighthouse", eeprom)
    yield scf
    scf.close_link()


def _sync(start) -> tuple:
    s = Syncer()
    start(s)
    s.wait()
    return s.success_args


def _read(cf, mem, addr: int, length: int) -> bytes:
    done = threading.Event()
    out: list[bytes] = []

    def got(m, a, data):
        if m.id == mem.id:
            out.append(bytes(data))
            done.set()

    cf.mem.mem_read_cb.add_callback(got)
    cf.mem.read(mem, addr, length)
    assert done.wait(5.0), "read not answered"
    cf.mem.mem_read_cb.remove_callback(got)
    return out[0]


@pytest.mark.timeout(40)
def test_a_cf21_lists_its_memories_in_registration_order(lh: SyncCrazyflie, eeprom: Path) -> None:
    # mem.c numbers handlers as they register: EEPROM (configblockInit), trajectory memory
    # (commanderInit), tester (memInit), then deckInit: 1-wire per deck, deck memory, DFU,
    # and the Lighthouse deck driver's memory
    t = MemoryElement
    assert [m.type for m in lh.cf.mem.mems] == [t.TYPE_I2C, t.TYPE_TRAJ, t.TYPE_MEMORY_TESTER,
                                                t.TYPE_1W, t.TYPE_DECK_MEMORY,
                                                t.TYPE_DECKCTRL_DFU, t.TYPE_LH]
    sizes = {m.type: m.size for m in lh.cf.mem.mems}
    assert sizes[t.TYPE_I2C] == 0x1FFF and sizes[t.TYPE_TRAJ] == 4096
    # lighthouse_position_est.c:62: calibration pages start at 0x1000, then
    # CONFIG_DECK_LIGHTHOUSE_MAX_N_BS (4 by default, Kconfig:271-274) stations of 61 bytes
    assert sizes[t.TYPE_LH] == 0x1000 + 4 * 61
    flow = _open("flow", eeprom)
    try:
        assert [m.type for m in flow.cf.mem.mems] == [t.TYPE_I2C, t.TYPE_TRAJ,
                                                      t.TYPE_MEMORY_TESTER, t.TYPE_1W,
                                                      t.TYPE_DECK_MEMORY, t.TYPE_DECKCTRL_DFU]
        ow = flow.cf.mem.get_mems(t.TYPE_1W)[0]
        _sync(lambda s: ow.update(s.success_cb))
        # flowdeck_v1v2.c: vid 0xBC, pid 0x0F, "bcFlow2"
        assert ow.valid and (ow.vid, ow.pid) == (0xBC, 0x0F)
        assert ow.elements["Board name"] == "bcFlow2"
    finally:
        flow.close_link()


@pytest.mark.timeout(40)
def test_one_wire_memory_names_the_deck_and_can_be_rewritten(lh: SyncCrazyflie) -> None:
    ow = lh.cf.mem.get_mems(MemoryElement.TYPE_1W)[0]
    _sync(lambda s: ow.update(s.success_cb))
    assert ow.valid and (ow.vid, ow.pid) == (0xBC, 0x10)  # lighthouse.c
    assert ow.elements["Board name"] == "bcLighthouse4"
    ow.elements["Board revision"] = "D"
    _sync(lambda s: ow.write_data(s.success_cb))
    _sync(lambda s: ow.update(s.success_cb))
    assert ow.valid and ow.elements["Board revision"] == "D"
    _sync(lambda s: ow.erase(s.success_cb))
    _sync(lambda s: ow.update(s.success_cb))
    assert not ow.valid


@pytest.mark.timeout(60)
def test_eeprom_config_block_and_persistent_store(lh: SyncCrazyflie, eeprom: Path) -> None:
    cf = lh.cf
    ee = cf.mem.get_mems(MemoryElement.TYPE_I2C)[0]
    _sync(lambda s: ee.update(s.success_cb))
    # configblockeeprom.c defaults: channel 80, 2M, address 0xE7E7E7E7E7, trims 0
    assert ee.valid and ee.elements["radio_channel"] == 80 and ee.elements["radio_speed"] == 2
    assert ee.elements["radio_address"] == 0xE7E7E7E7E7
    ee.elements["radio_channel"] = 42
    ee.elements["pitch_trim"] = 0.5
    _sync(lambda s: ee.write_data(s.success_cb))
    # a persistent parameter lands in the key-value store at 1024 as "prm/group.name"
    s = Syncer()
    cf.param.persistent_store("ctrlMel.kp_xy", s.success_cb)
    s.wait()
    # cflib's I2CElement handles only its own reads at 0 and 16 (and fails on others)
    cf.mem.mem_read_cb.remove_callback(ee.new_data)
    raw = b"".join(_read(cf, ee, 1024 + i, 24) for i in range(0, 48, 24))
    cf.mem.mem_read_cb.add_callback(ee.new_data)
    assert raw[0] == 1  # kve.c: version byte
    key = b"prm/ctrlMel.kp_xy"
    full, key_len = struct.unpack_from("<HB", raw, 1)
    assert raw[4:4 + key_len] == key and full == 3 + len(key) + 4
    assert struct.unpack_from("<f", raw, 4 + key_len)[0] == pytest.approx(0.4)  # its default
    lh.close_link()
    # the next power-on reads the new config block
    again = _open("lighthouse", eeprom)
    try:
        ee2 = again.cf.mem.get_mems(MemoryElement.TYPE_I2C)[0]
        _sync(lambda s: ee2.update(s.success_cb))
        assert ee2.valid and ee2.elements["radio_channel"] == 42
        assert ee2.elements["pitch_trim"] == 0.5
    finally:
        again.close_link()


@pytest.mark.timeout(40)
def test_lighthouse_memories_read_and_write(lh: SyncCrazyflie) -> None:
    helper = LighthouseMemHelper(lh.cf)
    (geos,) = _sync(lambda s: helper.read_all_geos(s.success_cb))
    (calibs,) = _sync(lambda s: helper.read_all_calibs(s.success_cb))
    # CONFIG_DECK_LIGHTHOUSE_MAX_N_BS defaults to 4 (src/deck/drivers/src/Kconfig:271-274):
    # cflib asks for 16 and takes the failed reads of 4..15 as absent base stations
    assert sorted(geos) == [0, 1, 2, 3] and sorted(calibs) == [0, 1, 2, 3]
    # lighthouse_position_est.c:62 getSize = 0x1000 + 4 * sizeof(lighthouseCalibration_t) (61)
    assert lh.cf.mem.get_mems(MemoryElement.TYPE_LH)[0].size == 4340
    # two base stations known at power-on, as lighthouse.bsAvailable (0x3) says
    assert [bs for bs, g in geos.items() if g.valid] == [0, 1]
    assert [bs for bs, c in calibs.items() if c.valid] == [0, 1]
    g = LighthouseBsGeometry()
    g.origin = [1.0, 2.0, 3.0]
    g.rotation_matrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    g.valid = True
    (ok,) = _sync(lambda s: helper.write_geos({3: g}, s.success_cb))
    assert ok
    (geos,) = _sync(lambda s: helper.read_all_geos(s.success_cb))
    assert geos[3].valid and geos[3].origin == [1.0, 2.0, 3.0]
    # a fifth base station has no page (lighthouse_position_est.c:125 index < MAX_N_BS)
    (failed,) = _sync(lambda s: helper.write_geos({4: g}, s.success_cb))
    assert not failed
    # a calibration (61 bytes, packed) written with cflib's class reads back whole
    c = LighthouseBsCalibration()
    c.sweeps[0].phase, c.sweeps[1].tilt, c.uid, c.valid = 0.5, -0.25, 0x12345678, True
    (ok,) = _sync(lambda s: helper.write_calibs({2: c}, s.success_cb))
    assert ok
    (calibs,) = _sync(lambda s: helper.read_all_calibs(s.success_cb))
    got = calibs[2]
    assert got.valid and got.uid == 0x12345678
    assert (got.sweeps[0].phase, got.sweeps[1].tilt) == (0.5, -0.25)


@pytest.mark.timeout(40)
def test_deck_memory_lists_the_lighthouse_bitstream(lh: SyncCrazyflie) -> None:
    dm = lh.cf.mem.get_mems(MemoryElement.TYPE_DECK_MEMORY)[0]
    (decks,) = _sync(lambda s: dm.query_decks(s.success_cb))
    assert list(decks) == [0]
    d = decks[0]
    # lighthouse.h: the FPGA bitstream's required hash and size
    assert d.name == "bcLighthouse4" and d.is_valid and d.supports_read and d.supports_fw_upgrade
    assert (d.required_hash, d.required_length) == (0x563A0D3E, 104092)


def _fly_uploaded(scf: SyncCrazyflie, upload, traj_type: int) -> list[tuple[int, dict]]:
    """Upload, define id 1, take off to 0.5 m, start it relative; the truth log of the flight."""
    cf = scf.cf
    mem = cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0]
    upload(mem)
    assert mem.write_data_sync()
    hlc = cf.high_level_commander
    hlc.define_trajectory(1, 0, len(mem.trajectory), type=traj_type)
    log = kit.LogStream(cf, ("simTruth.x", "simTruth.y", "simTruth.z", "ctrltarget.x"))
    log.wait_for(lambda d: True, timeout=5.0)
    kit.wait_can_fly(cf)
    cf.commander.send_notify_setpoint_stop()
    hlc.takeoff(0.5, 1.5)
    up = log.wait_for(lambda d: d["simTruth.z"] > 0.45, timeout=15.0)
    assert up is not None, "did not take off"
    log.wait_ms(700)
    before = log.now_ms
    target0 = log.samples[-1][1]["ctrltarget.x"]
    hlc.start_trajectory(1, relative_position=True)
    # the drone's clock says when it took the command: the first target that moved
    moved = log.wait_for(lambda d: d["ctrltarget.x"] > target0 + 1e-4, timeout=10.0,
                         after_ms=before)
    assert moved is not None, "the trajectory did not start"
    log.wait_ms(3200)
    hlc.land(0.0, 1.5)
    log.stop()
    return [(ts - moved[0], d) for ts, d in log.between(moved[0] - 20, moved[0] + 3200)]


def _line(t: float) -> float:
    """x offset of both test trajectories: 0 → 0.5 m in 2 s, smooth (cubic Bézier 0,0,.5,.5)."""
    s = min(max(t / 2.0, 0.0), 1.0)
    return 0.5 * (3 * s * s - 2 * s ** 3)


def _check_follows(samples: list[tuple[int, dict]], x0: float, target0: float) -> None:
    # the commanded target is the trajectory itself.  The 100 Hz commander's first points
    # stay under the 1e-4 m threshold until 16 ms, and the 10 ms log period adds up to 10 ms:
    # the first moved sample comes 16–30 ms after the start, and each point is held 10 ms
    for ts, d in samples:
        if 0 <= ts <= 3000:
            t = ts / 1000.0
            got = d["ctrltarget.x"] - target0
            assert _line(t + 0.006) - 1e-3 <= got <= _line(t + 0.03) + 1e-3, (ts, got)
    # the truth flies it.  The default controller (PID) tracks absolute positions with a
    # P loop (posCtlPid.xKp 2 /s) and no velocity feed-forward (position_controller_pid.c),
    # so it lags a moving target by about v/kp = 0.375/2 ≈ 0.19 m at this peak speed; a
    # quarter metre bounds that, and the end point is reached
    lag = max(abs(d["simTruth.x"] - x0 - _line(ts / 1000.0)) for ts, d in samples if ts >= 0)
    assert 0.05 < lag < 0.25
    end = [d for ts, d in samples if 2800 <= ts <= 3200]
    assert end and all(abs(d["simTruth.x"] - x0 - 0.5) < 0.03 for d in end)
    assert all(abs(d["simTruth.z"] - 0.5) < 0.05 for _, d in samples)


@pytest.mark.timeout(60)
def test_uploaded_poly4d_trajectory_flies(lh: SyncCrazyflie) -> None:
    # the cubic 0.5·(3s² − 2s³), s = t/2, as t-coefficients: 0.375 t², −0.125 t³
    def upload(mem) -> None:
        zero = Poly4D.Poly([0.0] * 8)
        mem.trajectory = [Poly4D(2.0, Poly4D.Poly([0.0, 0.0, 0.375, -0.125, 0, 0, 0, 0]),
                                 zero, zero, zero)]

    samples = _fly_uploaded(lh, upload, 0)
    _check_follows(samples, samples[0][1]["simTruth.x"], samples[0][1]["ctrltarget.x"])


@pytest.mark.timeout(60)
def test_uploaded_compressed_trajectory_flies(lh: SyncCrazyflie) -> None:
    def upload(mem) -> None:
        mem.trajectory = [CompressedStart(0.0, 0.0, 0.0, 0.0),
                          CompressedSegment(2.0, [0.0, 0.5, 0.5], [], [], [])]

    samples = _fly_uploaded(lh, upload, 1)
    _check_follows(samples, samples[0][1]["simTruth.x"], samples[0][1]["ctrltarget.x"])
