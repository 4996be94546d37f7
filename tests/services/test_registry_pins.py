"""Pinned versions: an edit resealed by the documented scheme does not pass as the version.

The shipped versions are pinned in the package (``cfrl/rl/common/pins.json``); a lab's versions
in its own ``<root>/pins.json``, written by ``write_version``.  Each attack below recomputes
every hash the registry checks (the file's sha256 in the manifest, ``gains_sha256``, the id in
``version.sha256``) with the registry's own functions, so only the pins can refuse it.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from cfrl.cli.main import run
from cfrl.control import gains as g
from cfrl.control.gains import REPORT_TUNED
from cfrl.errors import ArtifactError
from cfrl.rl.common import artifact, pinning, registry
from cfrl.rl.common.policy import WEIGHTS_FILE
from cfrl.rl.hover.policy import load_policy
from tests.robustness_kit import write_proportional_policy

REPO = Path(__file__).resolve().parents[2]
REPO_POLICIES = REPO / "policies"


def _pin_script():
    spec = importlib.util.spec_from_file_location("pin_shipped", REPO / "scripts" / "pin_shipped.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def copy(env: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the shipped policies/ as the registry root."""
    root = env / "policies"
    shutil.copytree(REPO_POLICIES, root)
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    return root


def _reseal(v: Path, edit_manifest=None) -> None:
    """Recompute every hash of ``v`` as the registry does: files, gains_sha256, the id."""
    m = json.loads((v / artifact.MANIFEST).read_text())
    for rel in m["files"]:
        m["files"][rel] = artifact.sha256_file(v / rel)
    if "gains_sha256" in m:
        m["gains_sha256"] = g.load_file(v / registry.GAINS_FILE).sha256()
    if edit_manifest is not None:
        edit_manifest(m)
    raw = (json.dumps(m, indent=2, sort_keys=True) + "\n").encode()
    (v / artifact.MANIFEST).write_bytes(raw)
    (v / artifact.ID_FILE).write_text(artifact.content_id(raw, m["files"]) + "\n")
    artifact.verify_version(v)  # every check behind the id passes: only a pin can refuse it


def _edit_gains(v: Path, kp_xy: float = 4.9) -> None:
    data = json.loads((v / registry.GAINS_FILE).read_text())
    assert data["ctrlMel.kp_xy"] != kp_xy
    data["ctrlMel.kp_xy"] = kp_xy  # inside its bounds: a plausible gain
    (v / registry.GAINS_FILE).write_text(json.dumps(data, indent=2))


def _edit_weights(v: Path, value: float = 1e30) -> None:
    from safetensors.numpy import load_file, save_file

    w = load_file(str(v / WEIGHTS_FILE))
    save_file({k: np.full_like(a, value) for k, a in w.items()}, str(v / WEIGHTS_FILE))


def _refused(argv: list[str], capsys: pytest.CaptureFixture, *words: str) -> str:
    assert run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for w in words:
        assert w in err[0], err
    return err[0]


# -- the shipped versions ------------------------------------------------------------------

def test_the_package_pins_are_those_of_the_shipped_folder_and_all_verify() -> None:
    """scripts/pin_shipped.py --check: the package's pins are what policies/ holds today, and
    every shipped version resolves (pins included) from the repository's folder."""
    assert _pin_script().main(["--check"]) == 0
    pins = pinning.package_pins()
    assert set(pins) == {f"{k}/{n}" for k in artifact.KINDS for n in registry.list_versions(k, REPO_POLICIES)}
    for key, pin in pins.items():
        kind, name = key.split("/")
        assert registry.resolve(kind, name, REPO_POLICIES).id == pin["id"]
    assert "rl/common/pins.json" in (REPO / "pyproject.toml").read_text()  # shipped as package data


@pytest.mark.parametrize("own_pins", [True, False], ids=["with-policies-pins", "pins-file-deleted"])
def test_a_resealed_shipped_gain_set_is_refused_by_name(copy: Path, own_pins: bool,
                                                        capsys: pytest.CaptureFixture) -> None:
    if not own_pins:
        (copy / pinning.PINS_FILE).unlink()
    v = copy / "gains" / "v1"
    _edit_gains(v)
    _reseal(v)
    with pytest.raises(ArtifactError, match=r"shipped gains v1.*gains\.json differs"):
        registry.resolve_gains("v1", copy)
    for argv in (["gains", "show", "v1"], ["params", "push", "v1", "--dry-run"],
                 ["fly", "helix", "--gains", "v1"]):
        _refused(argv, capsys, "gains v1", "gains.json", "pins.json")
    assert registry.resolve("gains", "v2", copy).id == pinning.package_pins()["gains/v2"]["id"]


def test_a_resealed_shipped_version_renamed_still_claims_to_be_it(copy: Path,
                                                                   capsys: pytest.CaptureFixture) -> None:
    """Moved to gains/v9 with its manifest saying v9: it still has the shipped v1's created_utc."""
    v = copy / "gains" / "v1"
    _edit_gains(v)
    moved = copy / "gains" / "v9"
    v.rename(moved)
    _reseal(moved, lambda m: m.update(version="v9"))
    _refused(["gains", "show", "v9"], capsys, "shipped gains v1", "gains.json")
    _refused(["gains", "show", str(moved)], capsys, "shipped gains v1")


def test_a_resealed_shipped_hover_policy_is_refused_by_name(copy: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    v = copy / "hover" / "v1"
    _edit_weights(v)  # every weight 1e30
    _reseal(v)
    with pytest.raises(ArtifactError, match=r"shipped hover v1.*actor\.safetensors differs"):
        load_policy("v1", copy)
    _refused(["hover", "--policy", "v1"], capsys, "hover v1", "actor.safetensors")
    _refused(["policies", "show", "v1"], capsys, "hover v1")
    # Found by its new id: a refused version has no id to be found by.
    new_id = artifact.content_id((v / artifact.MANIFEST).read_bytes(),
                                 json.loads((v / artifact.MANIFEST).read_text())["files"])
    _refused(["hover", "--policy", new_id[:20]], capsys, "no hover versions")


def test_in_the_repository_s_folder_a_pinned_name_is_checked_whatever_it_claims(
        copy: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    """The rule for policies/ itself (here a copy standing for it): a version named as a shipped
    one must be it, even with its created_utc changed and the folder's own pins gone."""
    monkeypatch.setattr(pinning, "REPO_POLICIES", copy)
    (copy / pinning.PINS_FILE).unlink()
    v = copy / "hover" / "v2"
    _edit_weights(v, 0.0)
    _reseal(v, lambda m: m.update(created_utc="2031-01-01T00:00:00Z"))
    _refused(["hover", "--policy", "v2"], capsys, "shipped hover v2", "actor.safetensors")
    # Elsewhere the same folder is only a lab's version that claims nothing: it verifies.
    monkeypatch.setattr(pinning, "REPO_POLICIES", REPO_POLICIES)
    assert registry.resolve("hover", "v2", copy).manifest["created_utc"] == "2031-01-01T00:00:00Z"


def test_an_unedited_copy_of_a_shipped_version_is_accepted_anywhere(env: Path) -> None:
    lab = env / "lab"
    shutil.copytree(REPO_POLICIES / "gains" / "v1", lab / "gains" / "v4")
    assert registry.resolve_gains_ref("v4", lab).version_id == pinning.package_pins()["gains/v1"]["id"]


# -- a lab's own versions ----------------------------------------------------------------------

def _lab_gains(root: Path, **manifest) -> registry.Version:
    return registry.write_version(
        "gains", {registry.GAINS_FILE: json.dumps(REPORT_TUNED.to_params()).encode(), "report.md": b"# r\n"},
        {"gains_sha256": REPORT_TUNED.sha256(), "created_utc": "2030-05-01T10:00:00Z", **manifest}, root=root)


def test_write_version_pins_each_version_in_the_lab_s_pins_file(env: Path) -> None:
    root = env / "policies"
    g1 = _lab_gains(root)
    h1 = write_proportional_policy(root)
    g2 = _lab_gains(root)
    pins = pinning.read_pins(root / pinning.PINS_FILE)
    assert {k: p["id"] for k, p in pins.items()} == {"gains/v1": g1.id, "hover/v1": h1.id, "gains/v2": g2.id}
    assert pins["gains/v1"]["files"] == g1.manifest["files"]
    assert pins["gains/v1"]["created_utc"] == "2030-05-01T10:00:00Z"
    # A lab's own v1 (cfrl tune's numbering) is not the shipped v1: no claim, it resolves.
    assert registry.resolve("gains", "v1", root).id == g1.id != pinning.package_pins()["gains/v1"]["id"]


@pytest.mark.parametrize("kind", ["gains", "hover"])
def test_a_resealed_lab_version_is_refused_by_its_pin(env: Path, kind: str, monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture) -> None:
    root = env / "policies"
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    if kind == "gains":
        _lab_gains(root)
        _edit_gains(root / "gains" / "v1")
        argv = ["params", "push", "v1", "--dry-run"]
        edited = registry.GAINS_FILE
    else:
        write_proportional_policy(root)
        _edit_weights(root / "hover" / "v1")
        argv = ["hover", "--policy", "v1"]
        edited = WEIGHTS_FILE
    _reseal(root / kind / "v1")
    line = _refused(argv, capsys, f"{kind} v1", edited, str(root / pinning.PINS_FILE))
    assert "shipped" not in line
    rows = json.loads(_listing(["policies", "list", "--json"], capsys))["versions"]
    assert [r["valid"] for r in rows if r["kind"] == kind] == [False]


def test_a_malformed_lab_pins_file_is_named(env: Path, monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture) -> None:
    root = env / "policies"
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    _lab_gains(root)
    pins = root / pinning.PINS_FILE
    wrong_shape = json.dumps({"pins": {"gains/v1": {"id": "x"}}}).encode()
    for bad in (b"\xff\xfe\x00binary", b"[" * 100_000, wrong_shape):
        pins.write_bytes(bad)
        line = _refused(["gains", "show", "v1"], capsys, "pins.json")
        assert "binary" not in line
    with pytest.raises(ArtifactError, match="pins.json"):
        _lab_gains(root)  # nor is a new version pinned over it blindly


# -- messages and exit codes -------------------------------------------------------------------

def _listing(argv: list[str], capsys: pytest.CaptureFixture, code: int = 2) -> str:
    assert run(argv) == code
    return capsys.readouterr().out


def test_a_damaged_id_file_is_blamed_and_its_bytes_not_printed(env: Path, monkeypatch: pytest.MonkeyPatch,
                                                               capsys: pytest.CaptureFixture) -> None:
    root = env / "policies"
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    v = _lab_gains(root)
    for junk in (b"\x00\xffGARBAGE\x1b[31m" * 50, b"sha256:" + b"z" * 64 + b"\n", b""):
        (v.path / artifact.ID_FILE).write_bytes(junk)
        line = _refused(["gains", "show", "v1"], capsys, "version.sha256", "damaged")
        assert "manifest.json" not in line and "GARBAGE" not in line and "zzzz" not in line
    # A well-formed id that is not this version's: either file may have changed, both named.
    (v.path / artifact.ID_FILE).write_text("sha256:" + "0" * 64 + "\n")
    _refused(["gains", "show", "v1"], capsys, "manifest.json", "version.sha256", "sha256:000000000000")


def test_policies_list_exits_2_after_listing_a_version_that_fails(env: Path, monkeypatch: pytest.MonkeyPatch,
                                                                  capsys: pytest.CaptureFixture) -> None:
    root = env / "policies"
    monkeypatch.setenv("CFRL_POLICIES", str(root))
    write_proportional_policy(root)
    good = _lab_gains(root)
    assert run(["policies", "list"]) == 0
    capsys.readouterr()
    (root / "hover" / "v1" / "notes.txt").write_text("hello")
    for argv in (["policies", "list"], ["policies", "list", "--json"]):
        assert run(argv) == 2
        cap = capsys.readouterr()
        assert good.id in cap.out and "notes.txt" in " ".join(cap.out.split())  # listed first
        err = cap.err.strip().splitlines()
        assert len(err) == 1 and "hover/v1" in err[0] and "1 of 2" in err[0], err
    assert run(["policies", "list", "--kind", "gains"]) == 0  # the broken one is not asked for


def test_a_policies_folder_that_is_a_file_is_refused(env: Path, monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture) -> None:
    f = env / "policies.txt"
    f.write_text("not a folder\n")
    monkeypatch.setenv("CFRL_POLICIES", str(f))
    for argv in (["policies", "list"], ["policies", "list", "--json"], ["gains", "list"],
                 ["hover", "--policy", "v1"], ["gains", "show", "latest"]):
        line = _refused(argv, capsys, str(f), "not a folder")
        assert "CFRL_POLICIES" in line
    assert capsys.readouterr().out == ""
