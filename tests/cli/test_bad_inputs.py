"""Bad input to every command: one line on stderr, the documented exit code, no traceback,
and nothing written or changed (the working folder, the policies folder and the simulated
drone's EEPROM are hashed before and after each case).

The exit codes are the README's table ("Exit codes"); each case's expected words come from
what the input is, not from the code under test.  Every case is refused before a drone is
flown or a model trained, so each takes well under a second after the first imports.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import yaml
from workdir_kit import tree_state

from cfrl.cli.main import run

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"
NANOBENCH = Path("/work/shared/data/real_flights/nanobench_B5_helix_fast_rep1.csv")


def _cf(params: dict, **top: object) -> str:
    return yaml.safe_dump({"type": "persistent_param_state", "version": "1", **top, "params": params})


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A working folder with the bad inputs, a copy of the shipped policies and two real logs."""
    w = tmp_path_factory.mktemp("bad_inputs")
    (w / "binary.bin").write_bytes(bytes(range(256)) * 4)
    (w / "adir").mkdir()
    (w / "bad.json").write_text('{"ctrlMel.kp_xy": 0.4,')
    (w / "oob.json").write_text(json.dumps({"ctrlMel.kp_xy": 99.0}))
    (w / "nan.yaml").write_text("ctrlMel.kp_z: .nan\n")
    (w / "unknown.json").write_text(json.dumps({"ctrlMel.kp_banana": 1.0}))
    (w / "notmap.json").write_text("[1, 2, 3]")
    entry = {"is_stored": True, "default_value": 0.4, "stored_value": 0.5}
    (w / "cf_noversion.yaml").write_text(yaml.safe_dump({"type": "persistent_param_state",
                                                         "params": {"ctrlMel.kp_xy": entry}}))
    (w / "cf_v2.yaml").write_text(_cf({"ctrlMel.kp_xy": entry}).replace("version: '1'", "version: '2'"))
    (w / "cf_notype.yaml").write_text(yaml.safe_dump({"version": "1", "params": {"ctrlMel.kp_xy": entry}}))
    (w / "cf_field.yaml").write_text(_cf({"ctrlMel.kp_xy": {"is_stored": True, "stored_value": 0.5}}))
    (w / "cf_oob.yaml").write_text(_cf({"ctrlMel.kp_xy": {**entry, "stored_value": 50.0}}))
    (w / "cf_nostored.yaml").write_text(_cf({"ctrlMel.kp_xy": {**entry, "is_stored": False}}))
    (w / "cf_text.yaml").write_text(_cf({"ctrlMel.kp_xy": {**entry, "stored_value": "fast"}}))
    (w / "badyaml.yaml").write_text("type: [persistent_param_state\nparams: {\n")
    (w / "text.mcap").write_text("this is not an MCAP file\n")
    (w / "empty.mcap").write_bytes(b"")
    shutil.copytree(REPO_POLICIES, w / "policies")
    (w / "empty.toml").write_text("")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(w)
        mp.setenv("CFRL_POLICIES", str(w / "policies"))
        mp.setenv("CFRL_SIM_EEPROM", str(w / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(w / "empty.toml"))
        mp.delenv("CFRL_URI", raising=False)
        for name in ("a", "b"):  # two short real flight logs for compare-logs
            assert run(["sim", "fly", "helix", "--backend", "numpy", "--duration", "2",
                        "--log", str(w / f"{name}.mcap"), "--json"]) == 0
        yield w


_state = tree_state


# (argv, exit code, words the one line must contain); PATHS: binary.bin, adir … in `work`.
CASES: list[tuple[list[str], int, str]] = [
    # gain sets: files, names, versions
    (["params", "push", "binary.bin", "--dry-run"], 2, "not a text file"),
    (["params", "push", "adir", "--dry-run"], 2, "is a folder"),
    (["params", "push", "bad.json", "--dry-run"], 2, "not valid JSON"),
    (["params", "push", "oob.json", "--dry-run"], 2, "out of bounds"),
    (["params", "push", "nan.yaml", "--dry-run"], 2, "ctrlMel.kp_z is nan"),
    (["params", "push", "unknown.json", "--dry-run"], 2, "unknown gain 'kp_banana'"),
    (["params", "push", "notmap.json", "--dry-run"], 2, "expected a mapping"),
    (["params", "push", "nope", "--dry-run"], 2, "unknown gain set 'nope'"),
    (["params", "push", "v9", "--dry-run"], 2, "no gains version v9"),
    (["params", "push", "sha256:zz", "--dry-run"], 2, "version id"),
    (["params", "push", "sha256:00000000", "--dry-run"], 2, "no gains versions have an id"),
    (["params", "push", "[/]", "--dry-run"], 2, "unknown gain set '[/]'"),
    (["params", "diff", "binary.bin"], 2, "not a text file"),
    (["params", "diff", "adir"], 2, "is a folder"),
    (["fly", "helix", "--gains", "binary.bin"], 2, "not a text file"),
    (["fly", "step", "--gains", "adir"], 2, "is a folder"),
    (["hover", "--policy", "v1", "--gains", "oob.json"], 2, "out of bounds"),
    (["sim", "fly", "helix", "--gains", "bad.json"], 2, "not valid JSON"),
    (["sim", "step", "--gains", "binary.bin"], 2, "not a text file"),
    # cfclient parameter files, as cflib's ParamFileManager judges them
    (["params", "import", "binary.bin"], 2, "not a text file"),
    (["params", "import", "adir"], 2, "is a folder"),
    (["params", "import", "missing.yaml"], 2, "does not exist"),
    (["params", "import", "badyaml.yaml"], 2, "not valid YAML"),
    (["params", "import", "cf_noversion.yaml"], 2, "Version field missing"),
    (["params", "import", "cf_v2.yaml"], 2, "Unsupported file version"),
    (["params", "import", "cf_notype.yaml"], 2, "Type field missing"),
    (["params", "import", "cf_field.yaml"], 2, "default_value"),
    (["params", "import", "cf_oob.yaml"], 2, "out of bounds"),
    (["params", "import", "cf_nostored.yaml"], 2, "nothing to import"),
    (["params", "import", "cf_text.yaml"], 2, "must be a number"),
    (["params", "push", "cf_v2.yaml", "--dry-run"], 2, "Unsupported file version"),
    # outputs that cannot be written, refused before connecting, flying or training
    (["params", "export", "/dev/full"], 2, "not a regular file"),
    (["params", "export", "adir"], 2, "is a folder"),
    (["params", "export", "--out", "/proc/x.yaml"], 2, "cannot create a file in /proc"),
    (["params", "export"], 2, "give the file once"),
    (["params", "export", "x.yaml", "--out", "y.yaml"], 2, "give the file once"),
    (["params", "pull", "--out", "/proc/x.json"], 2, "cannot create a file in /proc"),
    (["params", "pull", "--out", "adir"], 2, "is a folder"),
    (["compare-logs", "a.mcap", "b.mcap", "--plot", "/proc/c/x.png"], 2, "cannot create a file in /proc"),
    (["sim", "fly", "helix", "--plot", "/proc/x.png"], 2, "cannot create a file in /proc"),
    (["sim", "fly", "helix", "--log", "/dev/full"], 2, "not a regular file"),
    (["logs", "import", str(NANOBENCH), "--out", "/dev/full"], 2, "not a regular file"),
    (["fly", "helix", "--log", "/dev/full"], 2, "not a regular file"),
    (["fly", "helix", "--plot", "/proc/x.png", "--log", "f.mcap"], 2, "cannot create a file in /proc"),
    (["fly", "step", "--log=adir"], 2, "is a folder"),
    (["hover", "--policy", "v1", "--log", "/dev/full"], 2, "not a regular file"),
    (["eval", "hover", "--policy", "v1", "--plot", "/proc/x.png"], 2, "cannot create a file in /proc"),
    (["robustness", "--policy", "v1", "--plot", "adir"], 2, "is a folder"),
    (["sim", "replay", str(NANOBENCH), "--log", "/dev/full"], 2, "not a regular file"),
    # sim:// options: bad input, refused before a driver loads
    (["connect", "--uri", "sim://?deck=banana"], 2, "deck='banana'"),
    (["connect", "--uri", "sim://?loss=2"], 2, "loss=2"),
    (["connect", "--uri", "sim://?vbat=abc"], 2, "vbat='abc' is not a number"),
    (["connect", "--uri", "sim://?bogus=1"], 2, "unknown sim:// option 'bogus'"),
    (["params", "pull", "--uri", "sim://?latency_ms=-1"], 2, "latency_ms=-1"),
    (["fly", "helix", "--uri", "sim://?wind=1,2"], 2, "wind='1,2'"),
    (["params", "push", "report-tuned", "--uri", "sim://?seed=x"], 2, "seed='x' is not an integer"),
    (["params", "reset", "--uri", "sim://?backend=warp"], 2, "backend='warp'"),
    (["hover", "--policy", "v1", "--uri", "sim://?vbat=9"], 2, "vbat=9"),
    # a real radio with no Crazyradio: cflib's logged traceback stays out of it
    (["connect", "--uri", "radio://0/80/2M/E7E7E7E7E7"], 4, "Crazyradio"),
    # the artifact registries
    (["hover", "--policy", "v99"], 2, "no hover version v99"),
    (["hover", "--policy", "adir"], 2, "no manifest.json"),
    (["policies", "show", "v99"], 2, "no hover version v99"),
    (["policies", "show", "[bold]x[/]"], 2, "[bold]x[/]"),
    (["policies", "list", "--kind", "bogus"], 2, "unknown kind 'bogus'"),
    (["policies", "reproduce", "v99"], 2, "no hover version v99"),
    (["policies", "reproduce", "v1", "--kind", "wings"], 2, "unknown kind 'wings'"),
    (["policies", "export", "v1", "--onboard", "app"], 2, "only low-level policies"),
    (["policies", "export", "v99", "--onboard", "app"], 2, "no hover version v99"),
    (["policies", "export", "v5", "--onboard", "policies"], 2, "is not empty"),
    (["policies", "reproduce", "v1", "--tolerance-m", "-1"], 2, "--tolerance-m must be a finite"),
    (["policies", "reproduce", "v1", "--tolerance-m", "inf"], 2, "--tolerance-m must be a finite"),
    (["policies", "reproduce", "v1", "--keep", "adir"], 2, "--keep adir exists"),
    (["gains", "show", "v9"], 2, "no gains version v9"),
    (["gains", "check", "v9"], 2, "no gains version v9"),
    (["gains", "trim", "--model", "nope"], 2, "unknown model 'nope'"),
    (["gains", "trim", "--model", "cf2x", "--gains", "v99"], 2, "no gains version v99"),
    (["gains", "check", "binary.bin"], 2, "not a text file"),
    (["gains", "check", "v1", "--model", "nope"], 2, "nope"),
    (["eval", "hover", "--policy", "v1", "--episodes", "0"], 2, "--episodes"),
    (["eval", "hover", "--policy", "v99"], 2, "no hover version v99"),
    # flight logs
    (["logs", "info", "text.mcap"], 2, "text.mcap"),
    (["logs", "info", "missing.mcap"], 2, "missing.mcap"),
    (["logs", "export", "text.mcap", "--csv"], 2, "text.mcap"),
    (["logs", "check", "missing.mcap"], 2, "missing.mcap"),
    (["logs", "export", "a.mcap", "--csv", "--out", "/proc/csv"], 2, "cannot create a file in /proc"),
    (["logs", "export", "a.mcap", "--csv", "--out", "binary.bin"], 2, "is not a folder"),
    (["logs", "check", "adir"], 2, "is not a file"),
    (["compare-logs", "a.mcap"], 2, "at least two"),
    (["compare-logs", "a.mcap", "text.mcap"], 2, "text.mcap"),
    (["logs", "import", "missing.csv"], 2, "missing.csv"),
    (["logs", "import", "binary.bin"], 2, "binary.bin"),
    # flight parameters, refused before connecting
    (["fly", "helix", "--radius", "-1"], 2, "radius >= 0"),
    (["fly", "helix", "--speed", "5"], 2, "speed must be in"),
    (["fly", "helix", "--speed", "1", "--duration", "5"], 2, "not both"),
    (["fly", "helix", "--deck", "banana"], 2, "deck must be one of"),
    (["fly", "helix", "--setpoints", "weird"], 2, "setpoints must be one of"),
    (["fly", "helix", "f.mcap"], 2, "needs --log"),
    (["fly", "helix", "--uploaded", "--radius", "0.5", "--turns", "20", "--duration", "60"], 2,
     "does not fit the drone's trajectory memory"),
    (["fly", "step", "--axis", "w"], 2, "axis must be x, y or z"),
    (["fly", "step", "--size", "3"], 2, "at most 1 m"),
    (["hover", "--policy", "v1", "--target", "0", "0", "0.1"], 2, "at least 0.2 m"),
    (["hover", "--policy", "v1", "--duration", "0"], 2, "--duration must be in [1, 600] s"),
    (["hover", "--policy", "v1", "--onboard"], 2, "--onboard flies low-level policies"),
    (["hover", "--policy", "v5", "--onboard", "--uri", "sim://?app=adir"], 2, "no src/*.c"),
    (["hover", "--policy", "v5", "--uri", "sim://?app="], 2, "app= needs an app folder"),
    (["hover", "--policy", "v1", "--target", "50", "0", "1"], 2, "geofence"),
    # usage errors: one line too
    (["fly", "helix", "--bogus"], 2, "No such option: --bogus"),
    (["fly", "helix", "--radius", "abc"], 2, "--radius"),
    (["logs", "info"], 2, "Missing argument"),
    # training and simulation jobs
    # a fleet: the file and the gain set are checked before any link opens
    (["fleet", "status", "--fleet", "missing.yaml"], 2, "missing.yaml does not exist"),
    (["fleet", "status", "--fleet", "binary.bin"], 2, "binary.bin"),
    (["fleet", "params", "push", "nope", "--fleet", "missing.yaml"], 2, "unknown gain set 'nope'"),
    (["fleet", "params", "push", "v1", "--fleet", "bad.json"], 2, "bad.json"),
    (["fleet", "fly", "helix", "--fleet", "missing.yaml"], 2, "missing.yaml does not exist"),
    (["fleet", "fly", "helix", "--fleet", "missing.yaml", "--min-separation", "-1"], 2, "--min-separation"),
    (["fleet", "fly", "step", "--fleet", "missing.yaml"], 2, "missing.yaml does not exist"),
    (["fleet", "fly", "step", "--fleet", "missing.yaml", "--live", "70000"], 2, "--live"),
    (["fleet", "hover", "--fleet", "missing.yaml", "--policy", "v1", "--live", "0"], 2, "--live"),
    (["fleet", "fly", "step", "--fleet", "missing.yaml", "--axis", "w"], 2, "axis must be x, y or z"),
    (["fleet", "fly", "step", "--fleet", "missing.yaml", "--settle", "0.1"], 2, "--settle"),
    (["fleet", "hover", "--fleet", "missing.yaml", "--policy", "v1"], 2, "missing.yaml does not exist"),
    (["fleet", "hover", "--fleet", "missing.yaml", "--policy", "v1", "--tolerance", "-1"], 2, "--tolerance"),
    (["fleet", "land", "--fleet", "missing.yaml"], 2, "missing.yaml does not exist"),
    (["train", "hover", "--approach", "bogus"], 2, "bogus"),
    (["train", "hover", "--seed", "-1"], 2, "--seed"),
    (["train", "hover", "--max-wall-s", "0"], 2, "--max-wall-s"),
    (["train", "hover", "--approach", "rates", "--max-wall-s", "nan"], 2, "--max-wall-s"),
    (["tune", "--sim", "--config", "nope"], 2, "nope"),
    (["robustness", "--policy", "v1", "--magnitudes", "abc"], 2, "abc"),
    (["robustness", "--policy", "v1", "--axes", "q"], 2, "q"),
    (["sim", "step", "--axis", "q"], 2, "axis must be x, y or z"),
    (["sim", "fly", "helix", "--backend", "nope"], 2, "nope"),
    (["sim", "fly", "helix", "--duration", "0"], 2, "duration > 0"),
    (["sim", "replay", "missing.csv"], 2, "missing.csv"),
    (["sim", "calibrate", "missing.csv", "--name", "lab"], 2, "missing.csv"),
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("argv,code,words", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_is_one_line_and_changes_nothing(work: Path, argv: list[str], code: int, words: str,
                                                   capsys: pytest.CaptureFixture) -> None:
    before = _state(work)
    capsys.readouterr()
    rc = run(argv)
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code, (rc, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("error:"), err
    assert words.lower() in lines[0].lower(), lines[0]
    assert not out.strip(), out
    assert _state(work) == before  # nothing written, nothing changed


@pytest.mark.timeout(120)
@pytest.mark.parametrize("env", ["/proc/policies", "binary.bin"])
@pytest.mark.parametrize("argv", [["train", "hover", "--approach", "closed-loop"], ["tune", "--sim"],
                                  ["sim", "calibrate", str(NANOBENCH), "--name", "lab"]],
                         ids=["train", "tune", "calibrate"])
def test_an_unwritable_policies_folder_is_refused_before_training(
        work: Path, env: str, argv: list[str], monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setenv("CFRL_POLICIES", env)
    before = _state(work)
    capsys.readouterr()
    assert run(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("policies folder" in err[0] or "models folder" in err[0]), err
    assert _state(work) == before


def test_comparing_a_log_with_itself_warns(work: Path, capsys: pytest.CaptureFixture) -> None:
    capsys.readouterr()
    assert run(["compare-logs", "a.mcap", "a.mcap", "--json"]) == 0
    err = capsys.readouterr().err
    assert "a.mcap is the same flight as a.mcap" in err
    os.link(work / "a.mcap", work / "alias.mcap")  # the same file under another name
    try:
        assert run(["compare-logs", "a.mcap", "alias.mcap", "b.mcap", "--json"]) == 0
        err = capsys.readouterr().err
        assert "alias.mcap is the same flight as a.mcap" in err and "b.mcap is the same" not in err
    finally:
        (work / "alias.mcap").unlink()


def test_the_case_list_covers_every_command() -> None:
    import typer.main

    from cfrl.cli.main import app

    root = typer.main.get_command(app)
    names = set()
    for name, cmd in root.commands.items():  # type: ignore[attr-defined]
        sub = getattr(cmd, "commands", None)
        names |= {f"{name} {s}" for s in sub} if sub else {name}
    covered = {" ".join(a[:2]) if " ".join(a[:2]) in names else a[0] for a, _, _ in CASES}
    # scan and sim serve take no input that can be bad before they run; the realtime branch
    # owns sim serve's checks.  policies/gains list take only --kind/--json.
    missing = names - covered - {"scan", "sim serve", "gains list"}
    assert not missing, sorted(missing)
    assert len(CASES) >= 60


def test_the_readme_exit_code_table_is_complete() -> None:
    """Every exit code the exception tree and the CLI can give is in the README's table, and
    the table lists no other."""
    import re

    import cfrl.errors as errors
    from cfrl.cli.main import INTERRUPTED

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    table = readme[readme.index("| exit | meaning |"):]
    table = table[:table.index("\n\n")]
    listed = {int(m) for m in re.findall(r"^\| (\d+) \|", table, flags=re.M)}
    codes = {c.exit_code for c in vars(errors).values()
             if isinstance(c, type) and issubclass(c, errors.CfrlError)}
    assert listed == codes | {0, INTERRUPTED}


def test_paths_with_markup_are_printed_as_they_are(work: Path, capsys: pytest.CaptureFixture) -> None:
    """rich reads [/] as markup; a path holding it must print, not crash the output."""
    odd = work / "m[/]x"  # two folders, "m[" and "]x": the path reads m[/]x
    odd.mkdir(parents=True)
    try:
        capsys.readouterr()
        assert run(["sim", "fly", "helix", "--backend", "numpy", "--duration", "1",
                    "--plot", str(odd / "p.png")]) == 0
        assert f"plot: {odd / 'p.png'}" in capsys.readouterr().out
        assert run(["params", "push", str(odd / "g.json"), "--dry-run"]) == 2
        assert "m[/]x" in capsys.readouterr().err
    finally:
        shutil.rmtree(work / "m[")
