"""URI precedence, the config file, and the sim:// deck option (no link needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cfrl.config import DEFAULT_URI, FlightLimits, load_config, resolve_uri
from cfrl.errors import ConfigError
from cfrl.flight import units
from cfrl.flight.connection import uri_for_deck


@pytest.fixture
def config_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    path = tmp_path / "config.toml"
    path.write_text('uri = "udp://127.0.0.1:19851"\n\n[flight]\nmin_battery_v = 3.8\n'
                    "geofence_min = [-1, -1, -0.1]\ngeofence_max = [1, 1, 1.8]\n")
    monkeypatch.setenv("CFRL_CONFIG", str(path))
    monkeypatch.delenv("CFRL_URI", raising=False)
    return path


def test_uri_precedence_flag_env_file_default(config_file: Path, monkeypatch: pytest.MonkeyPatch):
    assert resolve_uri("radio://0/80/2M/E7E7E7E7E7") == "radio://0/80/2M/E7E7E7E7E7"
    monkeypatch.setenv("CFRL_URI", "udp://127.0.0.1:19850")
    assert resolve_uri(None) == "udp://127.0.0.1:19850"
    assert resolve_uri("sim://?deck=lighthouse") == "sim://?deck=lighthouse"
    monkeypatch.delenv("CFRL_URI")
    assert resolve_uri(None) == "udp://127.0.0.1:19851"
    monkeypatch.setenv("CFRL_CONFIG", str(config_file.parent / "absent.toml"))
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_uri(None)


def test_default_uri_without_config(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("CFRL_URI", raising=False)
    monkeypatch.delenv("CFRL_CONFIG", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert resolve_uri(None) == DEFAULT_URI == "sim://"


def test_config_file_limits(config_file: Path):
    cfg = load_config()
    assert cfg.uri == "udp://127.0.0.1:19851" and cfg.source == str(config_file)
    assert cfg.flight.min_battery_v == 3.8
    assert cfg.flight.geofence_max == (1.0, 1.0, 1.8)
    assert cfg.flight.max_tilt_rad == pytest.approx(math.radians(35.0))


@pytest.mark.parametrize("body, match", [
    ("[flight]\nmax_tilt_deg = 200\n", "max_tilt_deg"),
    ("[flight]\nspeed = 3\n", "unknown key flight.speed"),
    ("colour = 'red'\n", "unknown keys colour"),
    ("[flight]\ngeofence_min = [0, 0]\n", "three numbers"),
    ("uri = \n", "not valid TOML"),
])
def test_bad_config_is_refused(tmp_path: Path, body: str, match: str):
    p = tmp_path / "c.toml"
    p.write_text(body)
    with pytest.raises(ConfigError, match=match):
        load_config(p)


def test_limits_validation():
    with pytest.raises(ConfigError, match="geofence"):
        FlightLimits(geofence_min=(0, 0, 0), geofence_max=(1, -1, 1))


def test_bare_sim_uri_gets_the_deck():
    assert uri_for_deck("sim://", "lighthouse") == "sim://?deck=lighthouse"
    assert uri_for_deck("sim://?loss=0.05", "flow") == "sim://?loss=0.05&deck=flow"
    # An explicit deck is the operator's choice: preflight then refuses a mismatch.
    assert uri_for_deck("sim://?deck=flow", "lighthouse") == "sim://?deck=flow"
    assert uri_for_deck("radio://0/80/2M/E7E7E7E7E7", "flow") == "radio://0/80/2M/E7E7E7E7E7"
    assert uri_for_deck("sim://", None) == "sim://"
    with pytest.raises(ConfigError, match="deck must be"):
        uri_for_deck("sim://", "optitrack")


def test_firmware_units_at_the_boundary():
    # Legacy pitch: the firmware's +10° (nose up) is -10° right-handed.
    np.testing.assert_allclose(units.attitude_from_firmware(5.0, 10.0, -90.0),
                               np.radians([5.0, -10.0, -90.0]))
    np.testing.assert_allclose(units.rates_from_firmware(180.0, -90.0, 0.0), [math.pi, -math.pi / 2, 0.0])
    wrapped = np.array([16_777_000, 16_777_200, 100, 300], dtype=float)
    np.testing.assert_array_equal(np.diff(units.unwrap_onboard_ms(wrapped)), [200, 116, 200])
    host = np.array([10.0, 10.013, 10.021, 10.035])  # receive jitter on a 10 ms clock
    np.testing.assert_allclose(units.host_times(host, np.array([0, 10, 20, 30])),
                               [10.0, 10.01, 10.02, 10.03])
