"""Real cflib against ``cfrl sim serve`` in a subprocess (``udp://``), and the server's faults."""

from __future__ import annotations

import json
import math
import random
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import simlink_kit as kit
from cflib.utils.power_switch import PowerSwitch

from cfrl.firmware.options import SimOptions
from cfrl.link.faults import DOWN, is_streamed
from cfrl.link.udp_server import SimServer

pytestmark = pytest.mark.usefixtures("cflib_drivers")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def probe(port: int, timeout: float = 0.2) -> bytes | None:
    """The scan probe cflib sends (one 0xFF byte); the reply or None."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(timeout)
        s.sendto(b"\xff", ("127.0.0.1", port))
        try:
            return s.recv(64)
        except TimeoutError:
            return None


class Served:
    """``cfrl sim serve`` running in a subprocess."""

    def __init__(self, port: int, eeprom: Path) -> None:
        self.port, self.eeprom = port, eeprom
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def uri(self) -> str:
        return f"udp://127.0.0.1:{self.port}"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "cfrl.cli.main", "sim", "serve", "--port", str(self.port),
             "--deck", "lighthouse", "--eeprom", str(self.eeprom)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60.0  # generous: imports on a loaded machine
        while probe(self.port) != b"\xff":
            assert self.proc.poll() is None, self.proc.stdout.read().decode()  # type: ignore[union-attr]
            assert time.monotonic() < deadline, "cfrl sim serve did not come up"
            time.sleep(0.1)

    def stop(self) -> str:
        assert self.proc is not None
        self.proc.terminate()  # SIGTERM: the server stops cleanly
        out, _ = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, out.decode()
        return out.decode()


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    s = Served(free_port(), tmp_path_factory.mktemp("serve") / "eeprom.json")
    s.start()
    yield s
    if s.proc is not None and s.proc.poll() is None:
        s.stop()


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("udp_toc_cache")


def power_cycle(served: Served) -> None:
    """Reboot the served drone the way cflib does for a locked Crazyflie."""
    ps = PowerSwitch(served.uri)
    ps.stm_power_cycle()
    ps.close()


@pytest.mark.timeout(60)
def test_connects_reads_and_writes_params(served: Served, cache: Path) -> None:
    # how fast open_link returns is the host's speed: bench/link_loop.py records it
    scf, _ = kit.connect(served.uri, cache)
    try:
        kit.check_toc(scf)
        kit.check_set_value(scf, "ctrlMel.kp_xy", 0.45)
        kit.check_set_value(scf, "pid_attitude.pitch_kd", 0.1234)
    finally:
        scf.close_link()


@pytest.mark.timeout(60)
def test_log_rate_and_flights(served: Served, cache: Path) -> None:
    scf, _ = kit.connect(served.uri, cache)
    try:
        kit.check_log_rate(scf)
        kit.check_takeoff_and_land(scf)
        kit.check_position_setpoints(scf)
    finally:
        scf.close_link()


@pytest.mark.timeout(60)
def test_watchdog_locks_and_power_switch_reboots(served: Served, cache: Path) -> None:
    scf, _ = kit.connect(served.uri, cache)
    kit.check_watchdog(scf)
    scf.close_link()
    power_cycle(served)
    scf, _ = kit.connect(served.uri, cache)  # the drone lived on across connections: rebooted
    try:
        kit.wait_can_fly(scf.cf)
        assert not kit.supervisor_bits(scf.cf) & (1 << 6)
    finally:
        scf.close_link()


@pytest.mark.timeout(60)
def test_emergency_stop_then_reboot(served: Served, cache: Path) -> None:
    scf, _ = kit.connect(served.uri, cache)
    kit.check_emergency_stop(scf)
    scf.close_link()
    ps = PowerSwitch(served.uri)
    ps.reboot_to_fw()
    ps.close()
    scf, _ = kit.connect(served.uri, cache)
    try:
        kit.wait_can_fly(scf.cf)
    finally:
        scf.close_link()


@pytest.mark.timeout(120)
def test_garbage_datagrams_leave_the_server_serving(served: Served, cache: Path) -> None:
    rng = random.Random(7)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(3000):
            port_channel = rng.randrange(256)
            body = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 40)))
            s.sendto(bytes((port_channel,)) + body, ("127.0.0.1", served.port))
        s.sendto(b"", ("127.0.0.1", served.port))
    assert served.proc is not None and served.proc.poll() is None
    # the receiving thread never waits on the firmware: once it has drained the flood queued
    # ahead of it in the socket (how long that takes is the host's speed, not the server's),
    # the scan probe is answered within cflib's scan timeout (0.1 s); a server that stopped
    # serving answers none of 30 probes
    assert any(probe(served.port, timeout=0.1) == b"\xff" for _ in range(30))
    scf, _ = kit.connect(served.uri, cache)
    try:
        scf.wait_for_params()
        assert scf.cf.param.get_value("deck.bcLighthouse4") == "1"
    finally:
        scf.close_link()
    power_cycle(served)  # the garbage may have stopped the motors or locked the drone


@pytest.mark.timeout(90)
def test_one_bad_setpoint_neither_freezes_the_link_nor_the_shutdown(tmp_path: Path) -> None:
    """Issue 13's reproduction: one legacy setpoint with yaw rate −2.94e14 deg/s to a drone that
    can fly (and a position setpoint with yaw 1e20) hung ``capAngle`` with the firmware locked."""
    s = Served(free_port(), tmp_path / "eeprom.json")
    s.start()
    try:
        scf, _ = kit.connect(s.uri, tmp_path / "cache")
        kit.wait_can_fly(scf.cf)
        scf.close_link()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.sendto(bytes.fromhex("388719656aaad68432069c85d7fe1e"), ("127.0.0.1", s.port))
            sock.sendto(b"\x70\x07" + struct.pack("<ffff", 0.0, 0.0, 0.5, 1e20),
                        ("127.0.0.1", s.port))
        time.sleep(0.2)  # the firmware's thread meets them on its next ticks
        assert probe(s.port, timeout=0.1) == b"\xff"  # cflib's scan waits 0.1 s
        scf, _ = kit.connect(s.uri, tmp_path / "cache")
        try:
            scf.wait_for_params()
            assert scf.cf.param.get_value("deck.bcLighthouse4") == "1"
        finally:
            scf.close_link()
    finally:
        assert s.proc is not None
        s.proc.terminate()
        # the bound: out within 2 s of SIGTERM whatever the firmware is doing
        out, _ = s.proc.communicate(timeout=2.0)
    assert s.proc.returncode == 0, out.decode()
    assert "late" in out.decode()  # the summary says how the drone kept time


@pytest.mark.timeout(90)
def test_a_persisted_value_survives_a_server_restart(served: Served, cache: Path) -> None:
    scf, _ = kit.connect(served.uri, cache)
    scf.wait_for_params()
    scf.cf.param.set_value("ctrlMel.kR_xy", 65000.0)
    stored = threading.Event()
    scf.cf.param.persistent_store("ctrlMel.kR_xy", lambda name, ok: ok and stored.set())
    assert stored.wait(5.0)
    scf.close_link()
    assert "stopped after" in served.stop()
    served.start()
    scf, _ = kit.connect(served.uri, cache)
    try:
        scf.wait_for_params()
        assert float(scf.cf.param.get_value("ctrlMel.kR_xy")) == 65000.0
    finally:
        scf.close_link()


# -- the command line ------------------------------------------------------------------------

@pytest.mark.timeout(30)
def test_cli_serves_for_a_duration_and_prints_one_json_object(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    from cfrl.cli.main import run

    port = free_port()
    code = run(["sim", "serve", "--port", str(port), "--duration", "0.5", "--json",
                "--eeprom", str(tmp_path / "e.json"), "--deck", "none"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["uri"] == f"udp://127.0.0.1:{port}" and summary["boots"] == 1
    assert 0.5 <= summary["served_s"] < 5.0


@pytest.mark.timeout(30)
@pytest.mark.parametrize("args, message", [
    (["--deck", "loco"], "deck='loco'"),
    (["--wind", "1,2"], "fx,fy,fz"),
    (["--loss", "1.5"], "loss=1.5"),
])
def test_cli_refuses_bad_options_with_one_line(args: list[str], message: str,
                                                capsys: pytest.CaptureFixture) -> None:
    from cfrl.cli.main import run

    assert run(["sim", "serve", "--port", "0", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.timeout(30)
def test_cli_reports_a_taken_port(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    from cfrl.cli.main import run

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        taken = s.getsockname()[1]
        assert run(["sim", "serve", "--port", str(taken), "--eeprom", str(tmp_path / "e")]) == 4
    assert "cannot serve on 127.0.0.1" in capsys.readouterr().err


# -- the server's faults, in-process (no cflib needed to see them) ------------------------------

def _ask(sock: socket.socket, raw: bytes, want_header: int, timeout: float = 5.0) -> bytes | None:
    """Send ``raw``; the first reply whose header matches, or None after ``timeout`` s (generous:
    a loaded host's firmware thread may answer late, and an answer returns at once)."""
    sock.sendto(raw, sock.getpeername())
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        sock.settimeout(max(deadline - time.monotonic(), 0.01))
        try:
            data = sock.recv(64)
        except TimeoutError:
            return None
        if data and data[0] & 0xF3 == want_header:
            return data
    return None


def _ask_for(sock: socket.socket, raw: bytes, match: Callable[[bytes], bool],
             timeout: float) -> bool:
    """Send ``raw``; whether a datagram ``match`` accepts arrives within ``timeout`` s."""
    sock.send(raw)
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        sock.settimeout(left)
        try:
            if match(sock.recv(64)):
                return True
        except TimeoutError:
            return False
    return False


@pytest.mark.timeout(30)
def test_server_drop_after_silences_each_client(tmp_path: Path) -> None:
    opts = SimOptions(drop_after_s=1.0, eeprom=tmp_path / "e.json")
    with SimServer(opts, port=0) as server, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", server.port))
        assert _ask(s, b"\xf0hi", 0xF0) == b"\xf0hi"
        time.sleep(1.1)
        assert _ask(s, b"\xf0hi", 0xF0, timeout=2.0) is None
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:  # a new client, a new link
            other.connect(("127.0.0.1", server.port))
            assert _ask(other, b"\xf0hi", 0xF0) == b"\xf0hi"


@pytest.mark.timeout(30)
def test_server_loss_drops_log_data_but_answers_every_request(tmp_path: Path) -> None:
    opts = SimOptions(loss=0.5, seed=3, eeprom=tmp_path / "e.json")
    with SimServer(opts, port=0) as server, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", server.port))
        for i in range(50):
            assert _ask(s, b"\x20" + struct.pack("<BH", 2, i), 0x20) is not None  # TOC items
        z = server.board.firmware.logs.table.toc.ids["stateEstimate.z"]
        assert _ask(s, b"\x51" + struct.pack("<BBBH", 6, 1, 7, z), 0x51) == b"\x51\x06\x01\x00"
        assert _ask(s, b"\x51\x03\x01\x01", 0x51) == b"\x51\x03\x01\x00"  # 100 Hz
        s.settimeout(0.05)
        stamps: list[int] = []
        deadline, ping = time.monotonic() + 20.0, 0.0
        # 2 s of the drone's clock (a loaded host may take longer to deliver them)
        while not stamps or stamps[-1] - stamps[0] < 2000:
            assert time.monotonic() < deadline
            if time.monotonic() - ping > 0.1:  # keep the link up, as cflib's pings do
                s.send(b"\xf0ping")
                ping = time.monotonic()
            try:
                data = s.recv(64)
            except TimeoutError:
                continue
            if data[0] & 0xF3 == 0x52:
                stamps.append(data[2] | data[3] << 8 | data[4] << 16)
        got = sum(1 for ts in stamps if ts <= stamps[0] + 2000)
        assert 0.3 * 200 < got < 0.7 * 200  # half of the 200 packets of 2 s lost


def _structured_garbage(rng: random.Random) -> Iterator[bytes]:
    """Valid headers on every port and channel with extreme floats, NaN, inf and truncation."""
    specials = [math.nan, math.inf, -math.inf, 3.4e38, -3.4e38, 1e20, -2.94e14, 0.0, 1.0]
    for port in range(16):
        for channel in range(4):
            for _ in range(12):
                cmd = rng.choice([0, 1, 2, 3, 5, 6, 7, 8, 10, 12, 13, rng.randrange(256)])
                floats = b"".join(struct.pack("<f", rng.choice(specials)) for _ in range(7))
                body = bytes((cmd,)) + bytes(rng.randrange(4)) + floats
                yield bytes((port << 4 | 0x0C | channel,)) + body[: rng.randrange(0, 31)]


@pytest.mark.timeout(60)
def test_every_port_fuzzed_leaves_every_reply_within_cflibs_timeouts(tmp_path: Path) -> None:
    opts = SimOptions(eeprom=tmp_path / "e.json", deck="lighthouse", backend="numpy")
    with SimServer(opts, port=0) as server, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", server.port))
        time.sleep(0.5)  # the drone becomes ready to fly: the garbage meets a drone that can
        sent = 0
        for raw in _structured_garbage(random.Random(13)):
            if raw[0] >> 4 == 0xF and raw[0] & 3 == 3:
                continue  # the radio chip's power switch: tested on its own
            s.send(raw)
            sent += 1
        assert sent > 700
        # cflib waits 0.1 s for a scan answer and 0.2 s before resending a request (which its
        # UDP driver never does): each must come within those
        assert probe(server.port, timeout=0.1) == b"\xff"
        # (replies to the garbage may still be on their way: wait for the one asked for)
        assert _ask_for(s, b"\xf0fuzz-ping", lambda d: d == b"\xf0fuzz-ping", 0.2)
        assert _ask_for(s, b"\x20\x03", lambda d: d[:2] == b"\x20\x03" and len(d) == 8, 0.2)
        assert _ask_for(s, b"\x50\x03", lambda d: d[:2] == b"\x50\x03" and len(d) == 10, 0.2)
        # queued requests are answered once the firmware has worked through the flood
        assert _ask_for(s, b"\x91\x01\x00", lambda d: d[:2] == b"\x91\x81", 5.0)
        fw = server.board.firmware
        assert fw is not None and server.board.loop is not None and server.board.loop.is_alive()
        # no packet handler failed; a starved host's skipped ticks are counted beside the
        # errors ("… behind the wall clock, skipped") and are the host's, not the firmware's
        assert [e for e in fw.errors if not e.startswith("controller:")
                and not e.endswith("behind the wall clock, skipped")] == []
        assert server.errors == []


@pytest.mark.timeout(30)
def test_loss_drops_the_same_packets_every_run_whatever_the_interleaving() -> None:
    from cfrl.link.faults import DOWN, UP, LinkFaults

    up = [b"\x70\x07" + bytes(16)] * 400
    down = [b"\x52\x01" + bytes(6)] * 400

    def run(order: list[str]) -> dict[str, list[int]]:
        f = LinkFaults(loss=0.3, seed=1)
        lost: dict[str, list[int]] = {UP: [], DOWN: []}
        n = {UP: 0, DOWN: 0}
        for d in order:
            raw = (up if d == UP else down)[n[d]]
            if not f.passes(raw, d):
                lost[d].append(n[d])
            n[d] += 1
        return lost

    a = run([UP, DOWN] * 400)
    b = run([UP] * 400 + [DOWN] * 400)  # the same packets, the directions interleaved otherwise
    assert a == b and 0.2 * 400 < len(a[UP]) < 0.4 * 400


@pytest.mark.timeout(90)
def test_server_bounds_each_clients_log_stream_and_forgets_idle_clients(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import cfrl.link.udp_server as udp

    # a sender slower than the stream whatever the host's speed (10 ms per datagram once a
    # client's backlog passes PACE_ABOVE, against the firmware's 16 blocks at 1 ms): the queue
    # must fill; with the default 0.2 ms pause a fast host's sender could keep up
    monkeypatch.setattr(udp, "PACE_S", 0.01)
    # a zero setpoint (commander port, no reply): keeps the client known without adding
    # replies to its queue, which the bound does not cover (a reply answers a request)
    keep_alive = b"\x30" + struct.pack("<fffH", 0.0, 0.0, 0.0, 0)
    opts = SimOptions(eeprom=tmp_path / "e.json", backend="numpy")
    with SimServer(opts, port=0) as server, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.connect(("127.0.0.1", server.port))
        z = server.board.firmware.logs.table.toc.ids["stateEstimate.z"]
        # 16 blocks at the firmware's minimum period (1 ms through START_BLOCK_V2): 16 kHz, to
        # a client that never reads its socket
        for blk in range(16):  # created before any streams, so each reply comes at once
            assert _ask(s, b"\x51" + struct.pack("<BBBH", 6, blk, 7, z), 0x51) is not None
        for blk in range(16):
            s.send(b"\x51" + struct.pack("<BBH", 8, blk, 1))

        def bounded() -> bool:
            # the bound is on streamed datagrams; the 16 start replies may queue behind them
            with server._tx_cv:
                return all(sum(is_streamed(raw, DOWN) for raw in q) <= udp.SEND_QUEUE_MAX
                           for q in server._tx.values())
        # a short idle limit only now: with it during set-up, a loaded host's firmware thread
        # could answer a request after the limit, to a client already forgotten
        monkeypatch.setattr(udp, "CLIENT_IDLE_S", 2.0)
        # the client stays alive while the stream backs up, however slowly a loaded host runs
        # the firmware's clock
        deadline = time.monotonic() + 30.0
        while server.send_dropped == 0 and time.monotonic() < deadline:
            last_sent = time.monotonic()
            s.send(keep_alive)
            assert bounded()
            time.sleep(0.1)
        assert bounded()
        assert server.send_dropped > 0
        assert server.clients_dropped == 0  # dropped samples, not a forgotten client
        # silent from now on: forgotten once the idle limit passes, then nothing sent to it
        while server._clients and time.monotonic() < last_sent + 30.0:
            time.sleep(0.05)
        assert time.monotonic() - last_sent >= 2.0  # not before the idle limit
        assert server.clients_dropped >= 1 and not server._clients
        with server._tx_cv:
            assert not any(server._tx.values())


def test_a_non_loopback_bind_is_warned_about(tmp_path: Path) -> None:
    from cfrl.link.udp_server import is_loopback

    assert is_loopback("127.0.0.1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0")
    with SimServer(SimOptions(eeprom=tmp_path / "e.json", backend="numpy"), host="0.0.0.0",
                   port=0) as server:
        assert server.warnings and "not a loopback address" in server.warnings[0]
