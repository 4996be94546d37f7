"""No flight log is overwritten without ``--overwrite``, and the default helix log survives a
trip through cfclient's CSV layout (``logs export --csv``, then ``logs import``).

Every command that writes ``--log`` refuses an existing file with one line before it connects
or flies, leaving the file byte for byte; ``--overwrite`` replaces it.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.realdata.cfclient import read_cfclient
from cfrl.telemetry import read_flight
from tests.robustness_kit import write_proportional_policy

EARLIER = b"an earlier flight's log: not to be lost\n"
SHORT_HELIX = ["fly", "helix", "--duration", "3", "--height", "0.1", "--radius", "0.1"]


@pytest.fixture(scope="module")
def env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    root = tmp_path_factory.mktemp("log_overwrite")
    (root / "empty.toml").write_text("")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CFRL_SIM_EEPROM", str(root / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(root / "empty.toml"))
        mp.setenv("CFRL_POLICIES", str(root / "policies"))
        mp.delenv("CFRL_URI", raising=False)
        mp.chdir(root)
        write_proportional_policy(root / "policies")
        yield root


@pytest.fixture
def no_link(monkeypatch: pytest.MonkeyPatch) -> None:
    """A refusal must come before any link opens."""
    import cfrl.services.flight_run as fr

    def connect(*_a, **_k):
        raise AssertionError("connected before refusing the log")

    monkeypatch.setattr(fr, "connect", connect)


def _refused(argv: list[str], capsys: pytest.CaptureFixture, *words: str) -> str:
    assert run(argv) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for w in words:
        assert w in err[0], err
    return err[0]


def _real_flight() -> Path:
    from cfrl.realdata.paths import shared_flight

    try:
        return shared_flight("circle")
    except Exception:  # noqa: BLE001 - without the shared flights any path shows the order
        return Path("no-such-flight.csv")


@pytest.mark.timeout(60)
@pytest.mark.parametrize("argv", [
    SHORT_HELIX + ["--log", "{log}"],
    SHORT_HELIX + ["--json", "--log", "{log}"],
    ["fly", "step", "--size", "0.1", "--log", "{log}"],
    ["hover", "--policy", "v1", "--duration", "1", "--log", "{log}"],
    ["sim", "fly", "helix", "--backend", "numpy", "--duration", "1", "--log", "{log}"],
    ["sim", "replay", "{flight}", "--fast", "--log", "{log}"],
], ids=["fly-helix", "fly-helix-json", "fly-step", "hover", "sim-fly-helix", "sim-replay"])
def test_an_existing_log_is_refused_and_kept(env: Path, argv: list[str], no_link: None,
                                             capsys: pytest.CaptureFixture) -> None:
    log = env / "earlier.mcap"
    log.write_bytes(EARLIER)
    args = [a.format(log=log, flight=_real_flight()) for a in argv]
    _refused(args, capsys, str(log), "already exists", "--overwrite")
    assert log.read_bytes() == EARLIER
    # --log=PATH, the other spelling, is refused the same way
    if args[-2] == "--log" and args[0] != "sim":
        _refused([*args[:-2], f"--log={log}"], capsys, "already exists")
        assert log.read_bytes() == EARLIER


@pytest.mark.timeout(60)
def test_logs_import_refuses_an_existing_log_unless_overwrite(env: Path,
                                                              capsys: pytest.CaptureFixture) -> None:
    flight = _real_flight()
    if not flight.exists():
        pytest.fail(f"the shared flights are needed: {flight}")
    log = env / "imported.mcap"
    log.write_bytes(EARLIER)
    _refused(["logs", "import", str(flight), "--out", str(log)], capsys, str(log), "already exists",
             "--overwrite")
    assert log.read_bytes() == EARLIER
    assert run(["logs", "import", str(flight), "--out", str(log), "--overwrite", "--json"]) == 0
    assert log.read_bytes() != EARLIER and read_flight(log).complete


@pytest.mark.parametrize("argv", [SHORT_HELIX, ["fly", "step"], ["hover", "--policy", "v1"],
                                  ["sim", "fly", "helix"]])
def test_overwrite_without_a_log_is_refused(env: Path, argv: list[str], no_link: None,
                                            capsys: pytest.CaptureFixture) -> None:
    _refused([*argv, "--overwrite"], capsys, "--overwrite", "--log")


@pytest.mark.timeout(60)
def test_sim_fly_helix_overwrites_only_when_asked(env: Path, capsys: pytest.CaptureFixture) -> None:
    log = env / "sim.mcap"
    argv = ["sim", "fly", "helix", "--backend", "numpy", "--duration", "1", "--log", str(log), "--json"]
    assert run(argv) == 0
    first = log.read_bytes()
    _refused(argv, capsys, "already exists")
    assert log.read_bytes() == first
    log.write_bytes(EARLIER)
    assert run([*argv, "--overwrite"]) == 0
    assert read_flight(log).complete


def _json(argv: list[str]) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = run(argv)
    text = out.getvalue()
    return rc, (json.loads(text[text.index("{"):]) if "{" in text else {})


@pytest.fixture(scope="module")
def helix_log(env: Path) -> tuple[Path, dict]:
    """A short default helix on sim://, logged over an earlier file with --overwrite."""
    log = env / "helix.mcap"
    log.write_bytes(EARLIER)
    rc, s = _json([*SHORT_HELIX, "--log", str(log), "--overwrite", "--json"])
    assert rc == 0, s
    return log, s


@pytest.mark.timeout(150)
def test_overwrite_replaces_the_earlier_log(helix_log: tuple[Path, dict]) -> None:
    log, s = helix_log
    assert s["log"] == str(log)
    f = read_flight(log)
    assert f.complete and f.info["trajectory"] == "helix" and len(f.state) > 200


@pytest.mark.timeout(150)
def test_the_default_helix_log_exports_to_csv_and_imports_back(helix_log: tuple[Path, dict], env: Path,
                                                               capsys: pytest.CaptureFixture) -> None:
    log, summary = helix_log
    out = env / "csv"
    rc, exported = _json(["logs", "export", str(log), "--csv", "--out", str(out), "--json"])
    assert rc == 0
    blocks = {f["block"]: Path(f["path"]) for f in exported["files"]}
    assert "host_setpoint" in blocks and "state" in blocks
    back_mcap = env / "back.mcap"
    rc, imported = _json(["logs", "import", str(out), "--out", str(back_mcap), "--json"])
    assert rc == 0, capsys.readouterr().err
    assert imported["format"] == "cfclient" and imported["issues"] == []  # it landed: no warning

    f = read_flight(log)
    back = read_cfclient(out)
    st = f.log_blocks["state"]
    keep = np.concatenate([[True], np.diff(st.onboard_ms) > 0])
    # The state is the drone's estimate, to the bit, on the drone's clock.
    np.testing.assert_array_equal(back.onboard_ms, st.onboard_ms[keep])
    np.testing.assert_array_equal(back.estimate.pos[:, 0], st.columns["stateEstimate.x"][keep])
    # Over the helix the setpoint imported is, at each state sample, one the host streamed.
    streamed = np.array([[s.data[k] for k in "xyz"] for s in f.setpoints if s.kind == "position"])
    # The imported times run on the drone's clock.  An event is placed on it as the export
    # places the setpoints: at the first host_setpoint row sent at or after it (its Timestamp,
    # the send time on the drone's clock).  Placing it by the host time at which the state
    # samples arrived instead would move it by the link's and a late drone's delay (0.3 s on
    # a starved host).
    with open(blocks["host_setpoint"], newline="") as fh:
        rows = [(int(r["Timestamp"]), float(r["host_time_s"])) for r in csv.DictReader(fh)]
    sent_ms = np.array([r[0] for r in rows])
    sent_host = np.array([r[1] for r in rows])

    def at(phase: str) -> float:
        ms = sent_ms[min(int(np.searchsorted(sent_host, f.first_event(phase).t - 1e-9)), len(rows) - 1)]
        i = int(np.searchsorted(back.onboard_ms, ms))
        return float(back.t[min(i, len(back.t) - 1)])

    t_start, t_end = at("trajectory_start"), at("trajectory_end")
    during = (back.t > t_start + 0.1) & (back.t < t_end - 0.1)
    assert during.sum() > 100
    for p in back.setpoint.pos[during]:
        assert np.min(np.abs(streamed - p).max(axis=1)) == 0.0
    # The flight window runs from take-off to the motors' stop, the manoeuvre is the helix.
    # Host events are placed on the drone's clock through the offset of the samples near them:
    # 0.2 s on a drone that kept time; a simulated drone starved of CPU (its own count, from the
    # flight's summary) fell behind by up to late_ms_max and jumped over skipped_ms, and a host
    # event near that can land that far off on its clock.
    rt = summary.get("sim_realtime") or {}
    slack = 0.2 + (rt.get("late_ms_max", 0) + rt.get("skipped_ms", 0)) / 1000.0
    a, b = imported["flight_window_s"]
    assert abs(a - at("takeoff")) < slack and b > at("landing") - slack, (a, at("takeoff"), rt)
    m0, m1 = imported["manoeuvre_window_s"]
    assert abs(m0 - t_start) < slack and abs(m1 - t_end) < slack, (m0, t_start, m1, t_end, rt)
    with open(blocks["host_setpoint"], newline="") as fh:
        header = next(csv.reader(fh))
    assert header == ["Timestamp", "setpoint.x", "setpoint.y", "setpoint.z", "setpoint.yaw", "host_time_s"]
