"""One clock thread for several simulated drones (``cfrl sim serve --drones N --clock shared``):
every drone ticks, each on its own onboard clock, a stopped one never again, a drone powered
off and on rejoins while the others run on."""

from __future__ import annotations

import struct
import threading
import time
from pathlib import Path

import pytest

from cfrl.firmware.board import SimCrazyflie
from cfrl.firmware.options import SimOptions
from cfrl.firmware.shared_clock import SharedClock


def _wait(cond, timeout: float = 30.0) -> bool:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.timeout(90)
def test_one_thread_ticks_every_drone_and_stops_each_alone(tmp_path: Path) -> None:
    clock = SharedClock()
    replies: list[tuple[bytes, object]] = []
    boards = [SimCrazyflie(SimOptions(backend="numpy", eeprom=tmp_path / f"e{i}.json", seed=i),
                           emit=lambda raw, client: replies.append((raw, client)), clock=clock)
              for i in range(3)]
    try:
        for b in boards:
            b.power_on(clock=False)
        assert all(b.firmware is not None and b.firmware.now_ms == 0 for b in boards)
        assert clock.thread is None  # nothing ticks before the clocks start
        for b in boards:
            b.start_clock()
        fws = [b.firmware for b in boards]
        assert _wait(lambda: all(fw.now_ms > 300 for fw in fws))  # type: ignore[union-attr]
        assert clock.thread is not None and [t for t in threading.enumerate()
                                             if t.name == "cfrl-sim-firmware"] == []
        # a packet posted to one drone is worked by the shared thread: a parameter write echoed
        fw1 = fws[1]
        assert fw1 is not None
        pid = fw1.params.toc.ids["ctrlMel.kp_xy"]
        boards[1].receive(bytes([(2 << 4) | 2]) + struct.pack("<Hf", pid, 0.55), "client")
        assert _wait(lambda: any(r[0] & 0xF3 == 0x22 and c == "client" for r, c in replies))
        assert float(fw1.params["ctrlMel.kp_xy"]) == pytest.approx(0.55)
        # drone 0 powered off: its clock stops for good, the others tick on
        fw0 = fws[0]
        assert fw0 is not None
        boards[0].power_off()
        stopped_at = fw0.now_ms
        others = [fw.now_ms for fw in fws[1:]]  # type: ignore[union-attr]
        assert _wait(lambda: all(fw.now_ms > o + 200 for fw, o in zip(fws[1:], others, strict=True)))  # type: ignore[union-attr]
        assert fw0.now_ms == stopped_at
        # and powered on again: a fresh firmware from 0 on the same clock
        boards[0].power_on()
        fresh = boards[0].firmware
        assert fresh is not None and fresh is not fw0
        assert _wait(lambda: fresh.now_ms > 200)
        assert boards[0].boots == 2
        late = boards[0].lateness()
        assert late.late_ms >= 0 and late.skipped_ms >= 0
    finally:
        for b in boards:
            b.close()
        clock.close()
    assert clock.thread is not None
    clock.thread.join(2.0)
    assert not clock.thread.is_alive()
