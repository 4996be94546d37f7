"""``cfrl gains trim``: a versioned gain set with the model's feed-forward, pushed through cflib."""

from __future__ import annotations

from pathlib import Path

import pytest

from cfrl.control.gains import FIRMWARE_DEFAULTS
from cfrl.flight import params as fp
from cfrl.flight.connection import connected
from cfrl.rl.common import registry
from cfrl.services.gains_trim import trim_gains
from cfrl.services.params import params_push
from cfrl.sim.models import load_named
from cfrl.sim.trim import feed_forward

FWCAL = "nanobench-cf21-fwcal"


@pytest.mark.timeout(240)
def test_trim_writes_a_version_that_pushes_its_feed_forward(tmp_path: Path,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    s = trim_gains(FWCAL, "firmware", root=tmp_path)
    ff = feed_forward(load_named(FWCAL))
    v = registry.resolve("gains", s["version"], tmp_path)
    assert v.manifest["feed_forward"] == ff.to_dict()
    gains = registry.load_version_gains(v)
    assert gains == ff.apply(FIRMWARE_DEFAULTS)
    # the report's helix on the model: the default feed-forward sags, the trim holds z
    h = s["helix"]
    assert h["base"]["rmse_m"]["z"] > 0.05
    assert h["trimmed"]["rmse_m"]["z"] < 0.005
    ref = registry.resolve_gains_ref(str(v.path), tmp_path)
    assert ref.extra_params == {"posCtlPid.thrustBase": float(ff.pid_thrust_base)}
    rep = params_push(str(v.path), "sim://?deck=lighthouse", persist=True)
    assert rep.verified and rep.persisted
    # the next power-on boots with the stored values (the EEPROM file): the PID's base too
    with connected("sim://?deck=lighthouse", timeout_s=20) as drone:
        got = fp.read_values(drone, ["ctrlMel.mass", "ctrlMel.massThrust", "posCtlPid.thrustBase"])
    assert got["posCtlPid.thrustBase"] == ff.pid_thrust_base
    assert got["ctrlMel.massThrust"] == pytest.approx(ff.mass_thrust, rel=1e-6)
    assert got["ctrlMel.mass"] == pytest.approx(ff.mass, rel=1e-6)
