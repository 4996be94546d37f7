"""sim:// URI options."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.errors import ConfigError
from cfrl.firmware.options import SimOptions, parse_uri


def test_defaults_and_every_option() -> None:
    assert parse_uri("sim://") == SimOptions()
    o = parse_uri("sim://?deck=lighthouse&loss=0.05&latency_ms=20&drop_after_s=3&vbat=3.9"
                  "&seed=7&backend=pybullet&eeprom=/tmp/e.json&wind=0.01,0,-0.02&safelink=0")
    assert o.deck == "lighthouse" and o.loss == 0.05 and o.latency_ms == 20.0
    assert o.drop_after_s == 3.0 and o.vbat == 3.9 and o.seed == 7 and o.backend == "pybullet"
    assert o.eeprom == Path("/tmp/e.json") and o.wind == (0.01, 0.0, -0.02)


@pytest.mark.parametrize("uri, message", [
    ("radio://0/80", "not a sim"),
    ("sim://?deck=loco", "deck="),
    ("sim://?loss=2", "loss="),
    ("sim://?loss=x", "not a number"),
    ("sim://?vbat=5", "vbat="),
    ("sim://?wind=1,2", "fx,fy,fz"),
    ("sim://?seed=1.5", "integer"),
    ("sim://?colour=red", "unknown sim:// option"),
    ("sim://?drop_after_s=0", "positive"),
    ("sim://?latency_ms=nan", "not finite"),
])
def test_bad_options_are_clear_errors(uri: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_uri(uri)


def test_model_option_builds_the_drone_from_a_named_model(tmp_path: Path, monkeypatch) -> None:
    from cfrl.firmware.firmware import Firmware
    from cfrl.model import DEFAULT_MODEL
    from cfrl.sim.aero import AeroOptions
    from cfrl.sim.models import save_model

    monkeypatch.setenv("CFRL_POLICIES", str(tmp_path))
    heavy = DEFAULT_MODEL.replace(mass=0.031)
    save_model("heavy", heavy, AeroOptions(drag=True), {})
    o = parse_uri("sim://?model=heavy")
    assert o.model == "heavy" and SimOptions().model == "cf2x"
    fw = Firmware(o.with_changes(eeprom=tmp_path / "e.json"), lambda *_: None)
    assert fw.model.mass == 0.031 and fw.physics.aero.drag
    with pytest.raises(ConfigError, match="unknown model 'nope'"):
        Firmware(parse_uri("sim://?model=nope"), lambda *_: None)


@pytest.mark.parametrize(("changes", "message"), [
    ({"loss": 1.5}, "loss=1.5"),
    ({"deck": "radar"}, "deck='radar'"),
    ({"physics_dt": 0.005}, "physics_dt=0.005"),
])
def test_options_are_checked_on_construction(changes: dict, message: str) -> None:
    # however the options are made (flags of `cfrl sim serve`, a copy with changes), not only
    # through a sim:// URI
    with pytest.raises(ConfigError, match=message):
        SimOptions(**changes)
    with pytest.raises(ConfigError, match=message):
        SimOptions().with_changes(**changes)
