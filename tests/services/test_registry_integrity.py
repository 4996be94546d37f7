"""Tampered versions of both registries are refused, with the file named, by the library and
by the commands that would fly them (`cfrl hover`, `cfrl params push`), before any link opens.

Each attack is tried twice where it matters: as a careless edit, and with the version id
re-sealed by an attacker who knows the id scheme, so the checks behind the id (listing,
paths, links, gain values) are each shown to refuse on their own.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from cfrl.cli.main import run
from cfrl.control.gains import REPORT_TUNED
from cfrl.errors import ArtifactError
from cfrl.rl.common import artifact, registry
from cfrl.rl.common.policy import WEIGHTS_FILE
from cfrl.rl.hover.policy import load_policy
from tests.robustness_kit import write_proportional_policy


@pytest.fixture
def root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    r = tmp_path / "policies"
    write_proportional_policy(r)
    gains = REPORT_TUNED.to_params()
    registry.write_version("gains", {registry.GAINS_FILE: json.dumps(gains).encode(), "report.md": b"# r\n"},
                           {"gains_sha256": REPORT_TUNED.sha256()}, root=r)
    monkeypatch.setenv("CFRL_POLICIES", str(r))
    monkeypatch.setenv("CFRL_SIM_EEPROM", str(tmp_path / "eeprom.json"))
    (tmp_path / "empty.toml").write_text("")
    monkeypatch.setenv("CFRL_CONFIG", str(tmp_path / "empty.toml"))
    monkeypatch.delenv("CFRL_URI", raising=False)
    return r


def _manifest(v: Path) -> dict:
    return json.loads((v / artifact.MANIFEST).read_text())


def _write_manifest(v: Path, m: dict, reseal: bool) -> None:
    raw = (json.dumps(m, indent=2, sort_keys=True) + "\n").encode()
    (v / artifact.MANIFEST).write_bytes(raw)
    if reseal:  # an attacker who recomputes the id as the registry does
        (v / artifact.ID_FILE).write_text(artifact.content_id(raw, m["files"]) + "\n")


def _refused(argv: list[str], capsys: pytest.CaptureFixture, *names: str) -> str:
    assert run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for n in names:
        assert n in err[0], err
    return err[0]


def test_fresh_versions_verify_with_normal_modes_and_an_id(root: Path) -> None:
    for kind in ("hover", "gains"):
        v = registry.resolve(kind, "v1", root)
        assert v.id.startswith("sha256:") and len(v.id) == 7 + 64
        assert (v.path / artifact.ID_FILE).read_text().strip() == v.id
        assert stat.S_IMODE(v.path.stat().st_mode) == 0o755  # not mkdtemp's 0700
        for f in v.path.iterdir():
            assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
        assert registry.resolve(kind, v.id[:15], root).path == v.path  # found by its id too


def test_the_id_covers_the_manifest_and_every_file() -> None:
    files = {"a.bin": "0" * 64, "b.bin": "1" * 64}
    base = artifact.content_id(b"{}", files)
    assert artifact.content_id(b"{ }", files) != base
    assert artifact.content_id(b"{}", {**files, "b.bin": "2" * 64}) != base
    assert artifact.content_id(b"{}", {"a.bin": "0" * 64}) != base


def test_edited_gains_dropped_from_the_manifest_are_refused(root: Path,
                                                            capsys: pytest.CaptureFixture) -> None:
    """The issue's case: kp_xy 4.9 (inside its bounds) and gains.json removed from `files`."""
    v = root / "gains" / "v1"
    g = json.loads((v / registry.GAINS_FILE).read_text())
    g["ctrlMel.kp_xy"] = 4.9
    (v / registry.GAINS_FILE).write_text(json.dumps(g))
    m = _manifest(v)
    del m["files"][registry.GAINS_FILE]
    _write_manifest(v, m, reseal=False)
    with pytest.raises(ArtifactError, match=r"gains\.json is not listed"):
        registry.resolve_gains("v1", root)
    _refused(["params", "push", "v1", "--dry-run"], capsys, "gains.json", "not listed")
    _write_manifest(v, m, reseal=True)
    _refused(["params", "push", "v1", "--dry-run"], capsys, "gains.json", "not listed")


def test_gain_values_must_match_the_recorded_hash(root: Path, capsys: pytest.CaptureFixture) -> None:
    """gains.json edited and its file hash and the id re-sealed: gains_sha256 still refuses."""
    v = root / "gains" / "v1"
    g = json.loads((v / registry.GAINS_FILE).read_text())
    g["ctrlMel.kp_xy"] = 4.9
    (v / registry.GAINS_FILE).write_text(json.dumps(g))
    m = _manifest(v)
    m["files"][registry.GAINS_FILE] = artifact.sha256_file(v / registry.GAINS_FILE)
    _write_manifest(v, m, reseal=True)
    _refused(["params", "push", "v1", "--dry-run"], capsys, "gains.json", "gains_sha256")
    _refused(["gains", "show", "v1"], capsys, "gains.json")
    _refused(["fly", "helix", "--gains", "v1"], capsys, "gains.json")


def test_an_unlisted_file_is_refused(root: Path, capsys: pytest.CaptureFixture) -> None:
    v = root / "hover" / "v1"
    (v / "notes.txt").write_text("hello")
    _refused(["hover", "--policy", "v1"], capsys, "notes.txt", "not listed")
    assert load_policy is not None
    assert run(["policies", "list", "--json"]) == 2  # listed, then one line naming it
    rows = json.loads(capsys.readouterr().out)["versions"]
    bad = [r for r in rows if r["kind"] == "hover"][0]
    assert bad["valid"] is False and "notes.txt" in bad["error"]


def _stdout(argv: list[str], capsys: pytest.CaptureFixture) -> str:
    assert run(argv) == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("reseal", [False, True])
@pytest.mark.parametrize("kind,rel_of", [("hover", lambda m: m["policy"]["file"]),
                                         ("gains", lambda m: registry.GAINS_FILE)])
@pytest.mark.parametrize("bad", ["../../outside.bin", "/tmp/outside.bin", "sub/../../x.bin"])
def test_paths_leaving_the_version_are_refused(root: Path, tmp_path: Path, kind: str, rel_of, bad: str,
                                               reseal: bool, capsys: pytest.CaptureFixture) -> None:
    v = root / kind / "v1"
    m = _manifest(v)
    rel = rel_of(m)
    outside = (v / bad) if not bad.startswith("/") else tmp_path / "outside.bin"
    outside.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy(v / rel, outside)
    m["files"][bad] = artifact.sha256_file(outside)
    if kind == "hover":
        m["policy"]["file"] = bad
    _write_manifest(v, m, reseal)
    with pytest.raises(ArtifactError, match="leaves the version folder"):
        registry.resolve(kind, "v1", root)
    argv = ["hover", "--policy", "v1"] if kind == "hover" else ["params", "push", "v1", "--dry-run"]
    _refused(argv, capsys, bad, "leaves the version folder")


@pytest.mark.parametrize("kind", ["hover", "gains"])
def test_an_edited_manifest_is_refused(root: Path, kind: str, capsys: pytest.CaptureFixture) -> None:
    """config.env shapes a hover flight (action scale, target), defaults a gains version: an edit
    of the manifest alone changes no file hash, only the id catches it."""
    v = root / kind / "v1"
    m = _manifest(v)
    if kind == "hover":
        m["config"]["env"]["action_scale"] = 0.5
        m["policy"]["action_scale"] = 0.5
    else:
        m["defaults"] = "report-tuned"
    _write_manifest(v, m, reseal=False)
    with pytest.raises(ArtifactError, match=r"manifest\.json was changed"):
        registry.resolve(kind, "v1", root)
    argv = ["hover", "--policy", "v1"] if kind == "hover" else ["params", "push", "v1", "--dry-run"]
    _refused(argv, capsys, "manifest.json", "changed")
    (v / artifact.ID_FILE).unlink()
    _refused(argv, capsys, "version.sha256")


@pytest.mark.parametrize("kind", ["hover", "gains"])
def test_symlinks_are_refused(root: Path, tmp_path: Path, kind: str, capsys: pytest.CaptureFixture) -> None:
    v = root / kind / "v1"
    rel = WEIGHTS_FILE if kind == "hover" else registry.GAINS_FILE
    copy = tmp_path / "elsewhere.bin"
    shutil.copy(v / rel, copy)
    (v / rel).unlink()
    os.symlink(copy, v / rel)  # same bytes, same hash: only the link itself is wrong
    argv = ["hover", "--policy", "v1"] if kind == "hover" else ["params", "push", "v1", "--dry-run"]
    _refused(argv, capsys, rel, "symbolic link")
    # A version folder that is itself a link to somewhere else.
    os.unlink(v / rel)
    shutil.copy(copy, v / rel)
    moved = tmp_path / "moved"
    shutil.move(str(v), moved)
    os.symlink(moved, v)
    _refused(argv, capsys, "symbolic link")


def test_lists_show_the_ids(root: Path, capsys: pytest.CaptureFixture) -> None:
    rows = json.loads(_stdout(["policies", "list", "--json"], capsys))["versions"]
    want = {(k, registry.resolve(k, "v1", root).id) for k in ("hover", "gains")}
    assert {(r["kind"], r["id"]) for r in rows} == want
    (gid,) = [i for k, i in want if k == "gains"]
    g = json.loads(_stdout(["gains", "list", "--json"], capsys))
    assert g[0]["id"] == gid if isinstance(g, list) else g["versions"][0]["id"] == gid
    # Piped (not a terminal), the table prints the whole id.
    assert gid in _stdout(["gains", "list"], capsys)
    assert gid in _stdout(["policies", "list"], capsys)
