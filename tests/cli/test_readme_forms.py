"""The forms the command reference (docs/commands.md) and the commands' own examples show
work as written."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
import yaml
from cflib.localization.param_io import ParamFileManager

from cfrl.cli.main import run

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    monkeypatch.setenv("CFRL_POLICIES", str(REPO / "policies"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    monkeypatch.chdir(REPO)  # `policies/gains/v1` as docs/commands.md writes it
    return tmp_path


def _json(argv: list[str]) -> tuple[int, dict]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rc = run(argv)
    return rc, json.loads(out.getvalue()) if out.getvalue().strip() else {}


@pytest.mark.timeout(60)
def test_params_diff_takes_a_version_folder(here: Path) -> None:
    rc, s = _json(["params", "diff", "policies/gains/v1", "--json"])
    assert rc == 0 and s["gains"] == "gains/v1"
    want = json.loads((REPO / "policies/gains/v1/manifest.json").read_text())["gains_sha256"]
    assert s["gains_sha256"] == want and s["changed"] > 0


@pytest.mark.timeout(60)
def test_params_export_out_writes_a_file_cflib_reads(here: Path) -> None:
    out = here / "cf.yaml"
    rc, s = _json(["params", "export", "--out", str(out), "--json"])
    assert rc == 0 and s["out"] == str(out)
    states = ParamFileManager.read(str(out))
    assert states["ctrlMel.kp_xy"].is_stored and states["ctrlMel.kp_xy"].stored_value == pytest.approx(0.4)
    assert yaml.safe_load(out.read_text())["version"] == "1"
    assert not [p for p in here.iterdir() if p.name.startswith(".cf.yaml")]  # no temporary left
