"""The flight commands end to end: `cfrl fly helix`, `params`, `connect` through the CLI on
``sim://``, one session through `cfrl sim serve` over UDP, a link drop, and Ctrl-C (SIGINT)
delivered to a real `cfrl fly helix` process mid-flight.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from served import served_drone

from cfrl.cli.main import run
from cfrl.control.gains import FIRMWARE_DEFAULTS, REPORT_TUNED
from cfrl.errors import CfrlError
from cfrl.telemetry import read_flight

SIM_KEYS = {"rmse_m", "max_error_m"}
CHANNELS = {"/cf/state", "/cf/pose", "/tf", "/cf/gyro", "/cf/battery", "/cf/setpoint", "/cf/hl_command",
            "/cf/reference", "/cf/reference_path", "/cf/events", "/cf/params", "/cf/log/state",
            "/cf/log/attitude", "/cf/log/battery"}
META = {"command", "uri", "deck", "gains_id", "gains_sha256", "cfrl_version", "cflib_version",
        "start_utc", "trajectory"}


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("flight_cli")
    (root / "empty.toml").write_text("")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_SIM_EEPROM", str(root / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(root / "empty.toml"))
        mp.delenv("CFRL_URI", raising=False)
        yield root


def _run_json(argv: list[str]) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = run(argv)
    text = out.getvalue()
    return rc, (json.loads(text) if text.strip() else {})


@pytest.fixture(scope="module")
def lighthouse_helix(env: Path) -> tuple[int, dict]:
    """The default-gain helix on the Lighthouse deck, logged, as `--json` printed it."""
    return _run_json(["fly", "helix", "--deck", "lighthouse", "--log", str(env / "helix.mcap"), "--json"])


@pytest.mark.timeout(150)
def test_default_gain_lighthouse_helix_tracks_under_3cm(lighthouse_helix):
    rc, s = lighthouse_helix
    assert rc == 0, s
    assert s["uri"] == "sim://?deck=lighthouse"  # the bare sim:// got the deck asked for
    assert s["clock"] == "drone"  # the reference: what the drone took, when, on its clock
    for a in "xyz":
        assert s["rmse_m"][a] < 0.03, s["rmse_m"]
        assert s["truth_rmse_m"][a] < 0.03, s["truth_rmse_m"]
    assert s["samples"] > 800  # 10 s of the helix at 100 Hz, minus nothing much


@pytest.mark.timeout(150)
def test_helix_json_has_the_sim_keys_plus_log(lighthouse_helix, env: Path):
    rc, s = lighthouse_helix
    assert rc == 0
    assert SIM_KEYS <= set(s) and "log" in s
    assert set(s["rmse_m"]) == set(s["max_error_m"]) == {"x", "y", "z"}
    assert s["log"] == str(env / "helix.mcap")
    assert s["speed_m_s"] == pytest.approx(0.195, abs=0.001)


@pytest.mark.timeout(150)
def test_helix_log_opens_with_channels_and_metadata(lighthouse_helix):
    rc, s = lighthouse_helix
    log = read_flight(s["log"])
    assert log.complete and not log.warnings
    assert CHANNELS <= {c.topic for c in log.channels}
    assert META <= set(log.info)
    # No --gains: the drone's own gains flew, recognised as the firmware defaults.
    assert log.info["deck"] == "lighthouse" and log.info["gains_id"] == "current (= firmware)"
    assert log.info["gains_sha256"] == FIRMWARE_DEFAULTS.sha256()
    assert log.info["command"].startswith("cfrl fly helix --deck lighthouse")
    gains = json.loads(log.attachments["gains.json"])
    assert gains["ctrlMel.kp_xy"] == f32(0.4)
    assert [e.phase for e in log.events] == ["connected", "preflight", "takeoff", "hover",
                                             "trajectory_start", "trajectory_end", "landing", "landed"]
    assert log.params[0].data["stabilizer.controller"] == 2
    assert len(log.reference) == 501 and log.state.pos[-1, 2] < 0.1


@pytest.mark.timeout(60)
def test_link_drop_mid_helix_ends_nonzero_with_a_readable_log(env: Path, capsys):
    path = env / "drop.mcap"
    rc = run(["fly", "helix", "--deck", "lighthouse", "--uri", "sim://?deck=lighthouse&drop_after_s=6.5",
              "--log", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 4
    assert len(err) == 1 and "link to sim://?deck=lighthouse&drop_after_s=6.5 lost" in err[0], err
    log = read_flight(path)
    phases = [e.phase for e in log.events]
    assert "trajectory_start" in phases and phases[-1] == "link_lost"
    assert "trajectory_end" not in phases
    assert len(log.state) > 100


def _wait_for_event(path: Path, phase: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            try:
                if read_flight(path).first_event(phase) is not None:
                    return
            except CfrlError:
                pass  # nothing readable yet
        time.sleep(0.2)
    raise AssertionError(f"no {phase} event in {path} within {timeout_s} s")


@pytest.mark.timeout(90)
def test_sigint_mid_flight_lands_and_leaves_a_readable_log(env: Path):
    path = env / "sigint.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cfrl.cli.main", "fly", "helix", "--deck", "lighthouse", "--log", str(path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "MPLBACKEND": "Agg"})
    try:
        _wait_for_event(path, "trajectory_start", 40.0)
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 6, (out, err)
    assert "interrupted by the operator (SIGINT); landed" in err
    log = read_flight(path)
    assert log.complete
    phases = [e.phase for e in log.events]
    assert phases[-3:] == ["interrupted", "landing", "landed"]
    assert log.state.pos[-1, 2] < 0.1


@pytest.mark.timeout(90)
def test_push_then_pull_over_udp_through_cfrl_sim_serve(env: Path):
    with served_drone(env / "udp_eeprom.json", "lighthouse") as uri:
        rc, pushed = _run_json(["params", "push", "report-tuned", "--uri", uri, "--json"])
        assert rc == 0 and pushed["verified"] and pushed["changed"] > 10
        # A second connection (a second cflib program) finds the values on the same drone.
        rc, pulled = _run_json(["params", "pull", "--uri", uri, "--json"])
        assert rc == 0 and pulled["controller"] == "Mellinger"
        for name, want in REPORT_TUNED.to_params().items():
            assert pulled["gains"][name] == f32(want), name
        rc, diff = _run_json(["params", "diff", "report-tuned", "--uri", uri, "--json"])
        assert rc == 0 and diff["changed"] == 0


@pytest.mark.timeout(60)
def test_out_of_bounds_gain_file_is_one_line_and_exit_2(tmp_path: Path, env: Path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("ctrlMel.kR_xy: 7000000\n")
    assert run(["params", "push", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: gain ctrlMel.kR_xy = 7e+06 is out of bounds; allowed range [0, 500000]"]


@pytest.mark.timeout(60)
def test_deck_mismatch_through_the_cli_exits_5(env: Path, capsys):
    assert run(["fly", "helix", "--deck", "lighthouse", "--uri", "sim://?deck=flow"]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no lighthouse deck" in err[0]


@pytest.mark.timeout(60)
def test_connect_json(env: Path):
    rc, s = _run_json(["connect", "--uri", "sim://?deck=lighthouse", "--json"])
    assert rc == 0
    assert s["protocol_version"] >= 12 and s["decks"] == ["lighthouse"]
    assert 3.3 < s["battery_v"] < 4.3 and s["estimator"] == "Kalman"


@pytest.mark.parametrize("argv", [["connect"], ["scan"], ["params", "pull"], ["params", "push"],
                                  ["params", "diff"], ["params", "reset"], ["params", "import"],
                                  ["params", "export"], ["fly", "helix"], ["fly", "step"], ["hover"]])
def test_smoke_every_command_has_help_with_its_own_example(argv: list[str], capsys):
    assert run([*argv, "--help"]) == 0
    # the example is of this very command, not a copy of another's
    assert f"Example: cfrl {' '.join(argv)}" in " ".join(capsys.readouterr().out.split())


def _proportional_policy(root: Path) -> Path:
    """A closed-loop hover policy version whose network is a saturated proportional law,
    Δ = 0.05 m · tanh(20 · (target − pos)), written through the registry like a trained one.

    It isolates the flight loop (state conversion, 50 Hz timing, hold-until-reached, landing,
    logging) from how well a training run converged: its behaviour is known in advance.
    """
    import numpy as np

    from cfrl.rl.common.policy import WEIGHTS_FILE, Mlp
    from cfrl.rl.common.registry import write_version
    from cfrl.rl.hover.config import HoverEnvConfig
    from cfrl.rl.hover.policy import policy_manifest

    env = HoverEnvConfig(approach="closed-loop", target=(0.0, 0.0, 1.0))
    gain = 20.0
    w = np.zeros((3, 12), dtype=np.float32)
    w[:, :3] = -gain * np.eye(3)
    b = (gain * np.asarray(env.target)).astype(np.float32)
    net = Mlp((w,), (b,), "tanh")
    manifest = {"policy": policy_manifest(env, net, hover_pwm=0.0), "config": {"env": env.to_dict()}}
    return write_version("hover", {WEIGHTS_FILE: net.to_bytes()}, manifest, root=root).path


class _SlowClock:
    """``time`` for the simulated drone's real-time loop, running at ``rate`` × the wall clock:
    a simulated drone starved of CPU, whose clock falls behind without ever skipping."""

    def __init__(self, rate: float) -> None:
        self.rate, self._t0 = rate, time.monotonic()

    def monotonic(self) -> float:
        return self._t0 + (time.monotonic() - self._t0) * self.rate

    @staticmethod
    def sleep(seconds: float) -> None:
        time.sleep(seconds)


@pytest.mark.timeout(90)
def test_a_policy_flight_lasts_its_duration_on_the_drone_s_clock(env: Path, tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch):
    import cfrl.firmware.realtime as realtime

    root = tmp_path / "policies"
    _proportional_policy(root)
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    monkeypatch.setattr(realtime, "time", _SlowClock(0.7))
    log_path = env / "slow.mcap"
    rc, s = _run_json(["hover", "--policy", "v1", "--duration", "3", "--deck", "lighthouse",
                       "--tolerance", "10", "--log", str(log_path), "--json"])
    assert rc == 0, s
    log = read_flight(log_path)
    start, end = (log.first_event(p).t for p in ("trajectory_start", "trajectory_end"))
    k = (log.state.t >= start) & (log.state.t <= end)
    flown_ms = log.state.onboard_ms[k].max() - log.state.onboard_ms[k].min()
    # the policy waited for the drone: its last tick (2.98 s in) came once the drone's clock
    # was 2.98 s on, less the loop's slack (a 10 ms sample and two 20 ms ticks), from the
    # first tick's sample, which may just precede the start event (10 ms): 2920 ms of its own
    # time at least.  Paced by the host alone it flew 70 % of 3 s: 2.1 s.
    assert flown_ms >= 2980 - 50 - 10, flown_ms
    assert s["ticks"] == 150


@pytest.mark.timeout(90)
def test_hover_flies_a_verified_policy_to_the_target_and_lands(env: Path, tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch, capsys):
    root = tmp_path / "policies"
    version = _proportional_policy(root)
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    log_path = env / "hover.mcap"
    rc, s = _run_json(["hover", "--policy", "v1", "--target", "0.2", "-0.1", "0.8", "--duration", "8",
                       "--tolerance", "0.1", "--deck", "lighthouse", "--log", str(log_path), "--json"])
    assert rc == 0, s
    assert s["policy"] == "hover/v1" and s["approach"] == "closed-loop" and s["target"] == [0.2, -0.1, 0.8]
    assert s["final_distance_m"] < 0.10 and s["truth_final_distance_m"] < 0.10, s
    assert s["time_to_reach_s"] is not None and s["actions"] > 10
    # how punctual the host's 50 Hz policy loop was is a host figure (bench/); what the drone
    # did is judged above, and how its own clock kept up is reported
    assert s["late_ticks"] <= s["ticks"] and set(s["sim_realtime"]) == {
        "late_ms", "late_ms_max", "skipped_ms", "errors"}
    log = read_flight(log_path)
    assert log.info["policy_id"] == "hover/v1" and len(log.info["policy_sha256"]) == 64
    # The log names the exact bytes that flew: the version's content id, as `policies list` shows it.
    from cfrl.rl.common.registry import resolve

    assert log.info["policy_version_id"] == resolve("hover", "v1", root).id == s["policy_version_id"]
    assert "policy_manifest.json" in log.attachments
    assert [e.phase for e in log.events][-2:] == ["landing", "landed"]
    assert log.state.pos[-1, 2] < 0.1
    # Any positioning deck will do for a hover, but one there must be.
    assert run(["hover", "--policy", "v1", "--uri", "sim://?deck=none"]) == 5
    assert "has no positioning deck (Flow or Lighthouse)" in capsys.readouterr().err
    # A tampered weights file is refused before anything connects.
    weights = version / "actor.safetensors"
    data = bytearray(weights.read_bytes())
    data[-1] ^= 0xFF
    weights.write_bytes(bytes(data))
    assert run(["hover", "--policy", "v1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fails its sha256 check" in err[-1]
