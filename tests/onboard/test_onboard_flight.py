"""The exported app flown by the twin (``sim://?app=DIR``): its C built with the host compiler
against cfrl's firmware-layout headers and called from the simulated stabilizer as the
out-of-tree controller; ``cfrl hover --onboard`` through real cflib.

Expectations from outside the code under test: the struct layouts from the field lists of the
firmware's ``stabilizer_types.h`` / ``imu_types.h`` (sizes worked out by hand below, the C ABI's
alignment), the 5 cm bar of the issue, the setpoint count from the twin's own journal of what
its CRTP commander accepted, and the landing on a lost link from the truth of the physics.
"""

from __future__ import annotations

import ctypes
import json
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from onboard_kit import REPO_POLICIES, compiler

from cfrl.cli.main import run
from cfrl.errors import ConfigError, LinkError
from cfrl.onboard.export import export_onboard

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc or cc) on PATH")


@pytest.fixture(scope="module")
def apps(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("apps")
    out = {}
    for v in ("v5", "v6"):
        export_onboard(v, root / v, root=REPO_POLICIES)
        out[v] = root / v
    return out


@pytest.fixture
def shipped(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    monkeypatch.setenv("CFRL_POLICIES", str(REPO_POLICIES))
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.chdir(tmp_path)
    return REPO_POLICIES


# (struct, size) from the firmware's field lists: attitude_t / vec3_s = u32 + 3 floats (16),
# quaternion_t 4 floats (16), Axis3f 3 floats (12), baro_t 3 floats (12); sensorData_t =
# 3 Axis3f + baro (48) + uint64 (8-aligned at 48) = 56; state_t = 5 x 16 = 80; setpoint_t =
# u32 + 2 attitude + quaternion + float thrust + 4 vec3 (120) + bool (pad to 124) + 7 enums = 152;
# control_t = union of {3 int16 (+2 pad) + float, float + 3 floats, 4 floats} (16) + enum = 20
SIZES = {"sensorData_t": 56, "state_t": 80, "setpoint_t": 152, "control_t": 20}
OFFSETS = {("state_t", "position"): 32, ("state_t", "acc"): 64, ("sensorData_t", "gyro"): 12,
           ("sensorData_t", "interruptTimestamp"): 48, ("setpoint_t", "position"): 56,
           ("setpoint_t", "velocity_body"): 120, ("setpoint_t", "mode"): 124,
           ("control_t", "controlMode"): 16}


def test_app_structs_have_the_firmware_layout(tmp_path: Path) -> None:
    """cfrl's headers (as the app is built against them) and the ctypes mirror the twin fills
    agree with the sizes and offsets of the firmware's structs."""
    from cfrl.onboard import host_build as hb
    from cfrl.onboard.host_headers import HEADERS

    for name, text in HEADERS.items():
        (tmp_path / name).write_text(text)
    lines = [f'printf("{s} %zu\\n", sizeof({s}));' for s in SIZES]
    lines += [f'printf("{s}.{f} %zu\\n", offsetof({s}, {f}));' for s, f in OFFSETS]
    head = '#include <stdio.h>\n#include <stddef.h>\n#include "stabilizer_types.h"\n'
    (tmp_path / "layout.c").write_text(head + "int main(void) {\n" + "\n".join(lines) + "\nreturn 0;\n}\n")
    exe = tmp_path / "layout"
    subprocess.run([compiler(), "-std=gnu11", "-I", str(tmp_path), str(tmp_path / "layout.c"), "-o",
                    str(exe)], check=True, capture_output=True)
    got = dict(ln.split() for ln in subprocess.run([str(exe)], capture_output=True, text=True,
                                                   check=True).stdout.splitlines())
    assert {k: int(got[k]) for k in SIZES} == SIZES
    assert {k: int(got[f"{k[0]}.{k[1]}"]) for k in OFFSETS} == OFFSETS
    mirror = {"sensorData_t": hb.SensorData, "state_t": hb.State, "setpoint_t": hb.Setpoint,
              "control_t": hb.Control}
    assert {k: ctypes.sizeof(c) for k, c in mirror.items()} == SIZES
    for (s, f), off in OFFSETS.items():
        assert getattr(mirror[s], f).offset == off, (s, f)


def test_app_params_and_log_group_join_the_twins_tocs(apps: dict[str, Path]) -> None:
    """The app's cfrlpol group in the parameter and log TOCs, its values the C's; selecting
    the out-of-tree controller (6) runs the app, which flies the drone off the floor; a twin
    without an app keeps its controller (6 is past ControllerType_COUNT there)."""
    from cfrl.firmware.firmware import Firmware
    from cfrl.firmware.options import SimOptions

    fw = Firmware(SimOptions(app=apps["v5"], backend="numpy"), lambda raw, client: None)
    try:
        p = fw.params
        assert [s.entry.full_name for s in p.specs if s.entry.group == "cfrlpol"] == [
            "cfrlpol.enable", "cfrlpol.hover", "cfrlpol.tx", "cfrlpol.ty", "cfrlpol.tz"]
        assert p["cfrlpol.tz"] == pytest.approx(1.0)
        logs = dict(zip((e.full_name for e in fw.logs.table.toc.entries), fw.logs.table.getters, strict=True))
        assert {"cfrlpol.a0", "cfrlpol.steps", "cfrlpol.linkLost"} <= set(logs)
        p.write(p.toc.ids["stabilizer.controller"], 6)
        assert p["stabilizer.controller"] == 6 and fw.stabilizer.controller == "oot"
        fw.advance(500)
        assert logs["cfrlpol.steps"]() == 0 and max(fw.pwm) == 0  # not armed: idle
        p.write(p.toc.ids["cfrlpol.enable"], 1)
        for _ in range(4):
            fw.last_rx_ms = fw.now_ms  # a packet from the client: the link is up
            fw.advance(500)
        assert logs["cfrlpol.steps"]() == 200  # 100 Hz for 2 s of the drone's clock
        assert fw.truth_pos[2] > 0.5 and fw.errors == [] and logs["cfrlpol.linkLost"]() == 0
        fw.advance(1500)  # nothing heard for a second: crtpIsConnected() false
        steps = logs["cfrlpol.steps"]()
        # the app disarmed itself, and the parameter reads its C variable
        assert logs["cfrlpol.linkLost"]() == 1 and p["cfrlpol.enable"] == 0
        fw.advance(500)
        assert logs["cfrlpol.steps"]() == steps < 300
    finally:
        fw.close()
    plain = Firmware(SimOptions(backend="numpy"), lambda raw, client: None)
    try:
        plain.params.write(plain.params.toc.ids["stabilizer.controller"], 6)
        assert plain.stabilizer.controller == "pid" and plain.params["stabilizer.controller"] == 1
    finally:
        plain.close()


def test_no_compiler_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                 capsys: pytest.CaptureFixture) -> None:
    from cfrl.firmware.options import parse_uri

    app = tmp_path / "app"
    export_onboard("v5", app, root=REPO_POLICIES)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(ConfigError, match="needs a C compiler"):
        parse_uri(f"sim://?app={app}")
    monkeypatch.setenv("CFRL_POLICIES", str(REPO_POLICIES))
    assert run(["hover", "--policy", "v5", "--onboard", "--uri", f"sim://?app={app}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "C compiler" in err[0]


def test_an_app_of_another_version_is_refused(apps: dict[str, Path], shipped: Path,
                                              capsys: pytest.CaptureFixture) -> None:
    assert run(["hover", "--policy", "v5", "--onboard", "--uri", f"sim://?app={apps['v6']}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not hold hover v5" in err[0]


def test_window_setpoints_counts_the_journal_inside_the_window() -> None:
    from cfrl.services.hover_onboard import window_setpoints

    class Drone:
        def __init__(self, journal: list | None) -> None:
            self.journal = journal

        def received_setpoints(self) -> list | None:
            return self.journal

    d = Drone([(100, (0, 0, 1)), (200, (0, 0, 1)), (250, (0, 0, 1)), (300, (0, 0, 1))])
    assert window_setpoints(d, (150, 250)) == 2
    assert window_setpoints(d, (400, 500)) == 0
    assert window_setpoints(Drone(None), (0, 1)) is None


def _fly(args: list[str], capsys: pytest.CaptureFixture) -> dict:
    assert run(["hover", *args, "--onboard", "--duration", "8", "--json"]) == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    return json.loads(out[out.index("{"):])


@pytest.mark.timeout(180)
@pytest.mark.parametrize("version", ["v5", "v6"])
def test_hover_onboard_ends_within_5cm_streaming_nothing(version: str, apps: dict[str, Path], shipped: Path,
                                                         capsys: pytest.CaptureFixture) -> None:
    """Take-off to 0.3 m by the high-level commander, then the app alone for 8 s of the drone's
    clock: it ends within 5 cm of the 1 m target (the commander's hover would leave it 70 cm
    off), and the twin's CRTP commander took no streamed setpoint in that window."""
    s = _fly(["--policy", version, "--uri", f"sim://?app={apps[version]}"], capsys)
    assert s["onboard"] is True and s["controller"].startswith("out-of-tree")
    assert s["final_distance_m"] < 0.05, s["final_distance_m"]
    lo, hi = s["onboard_window_ms"]
    assert hi - lo >= 7900
    assert s["setpoints_streamed_onboard"] == 0


@pytest.mark.timeout(180)
def test_hover_onboard_exports_the_app_itself_on_a_bare_sim_uri(shipped: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    """v10 (rates, trained on nanobench-cf21-fwcal, centred on the hover it measures after
    take-off): ``sim://`` without ``app=`` gets the app exported and built for the flight."""
    s = _fly(["--policy", "v10", "--uri", "sim://?model=nanobench-cf21-fwcal"], capsys)
    assert "app=" in s["uri"] and s["setpoints_streamed_onboard"] == 0
    assert s["hover_command_pwm"]["measured"] is not None
    assert s["final_distance_m"] < 0.05, s["final_distance_m"]


@pytest.mark.timeout(180)
def test_lost_link_the_app_lands_on_the_firmwares_controller(apps: dict[str, Path], shipped: Path) -> None:
    """The link goes silent mid-flight (drop_after_s, on a served drone that stays powered):
    the host gives up, and the drone, on its own, stops the policy, lands (the physics' truth
    on the floor) and its motors stop."""
    from cfrl.firmware.options import SimOptions
    from cfrl.link.udp_server import SimServer
    from cfrl.services.hover_flight import hover

    with SimServer(SimOptions(app=apps["v5"], drop_after_s=10.0), port=0) as server:
        fw = server.board.firmware
        logs = dict(zip((e.full_name for e in fw.logs.table.toc.entries), fw.logs.table.getters, strict=True))
        seen: list[tuple[float, int]] = []  # (truth z m, linkLost) every 50 ms of the flight
        done = threading.Event()

        def watch() -> None:
            while not done.is_set():
                with fw.lock:
                    seen.append((fw.truth_pos[2], int(logs["cfrlpol.linkLost"]())))
                time.sleep(0.05)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            with pytest.raises(LinkError):
                hover(policy="v5", uri=server.uri, duration=15.0, onboard=True)
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline:
                with fw.lock:
                    if fw.truth_pos[2] < 0.05 and max(fw.pwm) == 0:
                        break
                time.sleep(0.2)
        finally:
            done.set()
            watcher.join()
        with fw.lock:
            assert fw.stabilizer.controller == "oot" and logs["cfrlpol.linkLost"]() == 1
            assert fw.truth_pos[2] < 0.05 and max(fw.pwm) == 0, (fw.truth_pos, fw.pwm)
            assert float(np.hypot(*fw.truth_pos[:2])) < 0.3  # came down where it flew
        lost_at = next(i for i, (_, lost) in enumerate(seen) if lost)
        assert seen[lost_at][0] > 0.6  # the policy held it near its 1 m target when the link died
