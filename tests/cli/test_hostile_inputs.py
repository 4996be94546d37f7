"""Hostile input (issue 25): files nested 100 000 deep, 5 000-digit integers, repeated keys and
binary bytes; out-of-range, non-finite and malformed options; ``sim://`` options the link
driver would only meet after loading; unwritable or never-ending EEPROM files.  Each case:
the README's exit code (2: bad input), exactly one line on stderr, no traceback, nothing on
stdout, nothing written or changed in the working folder, within its own time limit.

The expected words come from what the input is, not from the code under test.
"""

from __future__ import annotations

import shutil
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from workdir_kit import tree_state

from cfrl.cli.main import run

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"
DEEP = 100_000
DIGITS = "1" * 5000
CF_HEAD = "type: persistent_param_state\nversion: '1'\n"
ENTRY = "{is_stored: true, default_value: 0.4, stored_value: 0.5}"


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    w = tmp_path_factory.mktemp("hostile")
    binary = bytes(range(256)) * 4
    (w / "binary.bin").write_bytes(binary)
    (w / "adir").mkdir()
    # gain files (params push FILE)
    (w / "deep.json").write_text("[" * DEEP + "]" * DEEP)
    (w / "deep_obj.json").write_text('{"a":' * DEEP + "1" + "}" * DEEP)
    (w / "digits.json").write_text('{"ctrlMel.kp_xy": ' + DIGITS + "}")
    (w / "dup.json").write_text('{"ctrlMel.kp_xy": 0.4, "ctrlMel.kp_xy": 0.5}')
    (w / "dup_nested.json").write_text('{"gains": {"kp_z": 1.0, "kp_z": 1.5}}')
    (w / "deep.yaml").write_text("[" * 20_000 + "]" * 20_000)
    (w / "digits.yaml").write_text("ctrlMel.kp_xy: " + DIGITS + "\n")
    (w / "dup.yaml").write_text("ctrlMel.kp_xy: 0.4\nctrlMel.kp_xy: 0.5\n")
    # cfclient parameter files (params import)
    (w / "cf_deep.yaml").write_text(CF_HEAD + "params: " + "[" * 20_000 + "]" * 20_000 + "\n")
    (w / "cf_digits.yaml").write_text(
        CF_HEAD + "params:\n  ctrlMel.kp_xy: {is_stored: true, default_value: 0.4, stored_value: "
        + DIGITS + "}\n")
    (w / "cf_dup.yaml").write_text(
        CF_HEAD + f"params:\n  ctrlMel.kp_xy: {ENTRY}\n  ctrlMel.kp_xy: {ENTRY}\n")
    # config files (CFRL_CONFIG)
    (w / "empty.toml").write_text("")
    (w / "deep.toml").write_text("uri = " + "[" * DEEP + "]" * DEEP + "\n")
    (w / "digits.toml").write_text("[flight]\nmax_tilt_deg = " + DIGITS + "\n")
    # EEPROM files
    (w / "wrong.json").write_text("[1, 2]")
    (w / "eeprom_dup.json").write_text(
        '{"format": "cfrl-sim-eeprom", "version": 1, "params": {}, "params": {}}')
    (w / "eeprom_huge.json").write_text(
        '{"format": "cfrl-sim-eeprom", "version": 1, "params": {}, "pad": "' + "x" * 300_000 + '"}')
    # the policies, with hostile model files beside the shipped ones
    shutil.copytree(REPO_POLICIES, w / "policies")
    models = w / "policies" / "models"
    (models / "binmodel.json").write_bytes(binary)
    (models / "deepmodel.json").write_text("[" * DEEP + "]" * DEEP)
    (models / "dupmodel.json").write_text('{"format_version": 1, "format_version": 1}')
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(w)
        mp.setenv("CFRL_POLICIES", str(w / "policies"))
        mp.setenv("CFRL_SIM_EEPROM", str(w / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(w / "empty.toml"))
        mp.delenv("CFRL_URI", raising=False)
        yield w


_state = tree_state


def _connect(uri: str) -> list[str]:
    return ["connect", "--uri", uri]


# (argv, env overrides, exit code, words the one line must contain)
CASES: list[tuple[list[str], dict[str, str], int, str]] = [
    # gain files: nesting, digits, repeated keys
    (["params", "push", "deep.json", "--dry-run"], {}, 2, "nested too deep"),
    (["params", "push", "deep_obj.json", "--dry-run"], {}, 2, "nested too deep"),
    (["params", "diff", "deep.json"], {}, 2, "nested too deep"),
    (["params", "push", "digits.json", "--dry-run"], {}, 2, "too many digits"),
    (["params", "push", "dup.json", "--dry-run"], {}, 2, "'ctrlMel.kp_xy' appears twice"),
    (["params", "push", "dup_nested.json", "--dry-run"], {}, 2, "'kp_z' appears twice"),
    (["params", "push", "deep.yaml", "--dry-run"], {}, 2, "nested too deep"),
    (["params", "push", "digits.yaml", "--dry-run"], {}, 2, "too many digits"),
    (["params", "push", "dup.yaml", "--dry-run"], {}, 2, "'ctrlMel.kp_xy' appears twice"),
    (["gains", "check", "deep.json"], {}, 2, "nested too deep"),
    (["sim", "fly", "helix", "--gains", "dup.json"], {}, 2, "appears twice"),
    # cfclient parameter files
    (["params", "import", "cf_deep.yaml"], {}, 2, "nested too deep"),
    (["params", "import", "deep.json"], {}, 2, "nested too deep"),
    (["params", "import", "cf_digits.yaml"], {}, 2, "too many digits"),
    (["params", "import", "cf_dup.yaml"], {}, 2, "'ctrlMel.kp_xy' appears twice"),
    # the config file
    (["connect"], {"CFRL_CONFIG": "binary.bin"}, 2, "not a text file"),
    (["connect"], {"CFRL_CONFIG": "deep.toml"}, 2, "nested too deep"),
    (["connect"], {"CFRL_CONFIG": "digits.toml"}, 2, "too many digits"),
    (["connect"], {"CFRL_CONFIG": "adir"}, 2, "adir"),
    # model files
    (["sim", "serve", "--model", "binmodel"], {}, 2, "not a text file"),
    (["sim", "serve", "--model", "deepmodel"], {}, 2, "nested too deep"),
    (["sim", "serve", "--model", "dupmodel"], {}, 2, "'format_version' appears twice"),
    (_connect("sim://?model=binmodel"), {}, 2, "not a text file"),
    (["gains", "check", "v1", "--model", "binmodel"], {}, 2, "not a text file"),
    # sim serve's options
    (["sim", "serve", "--port", "70000"], {}, 2, "--port 70000"),
    (["sim", "serve", "--port", "-1"], {}, 2, "--port -1"),
    (["sim", "serve", "--seed", "-1"], {}, 2, "seed=-1"),
    (["sim", "serve", "--duration", "nan"], {}, 2, "--duration nan"),
    (["sim", "serve", "--duration", "inf"], {}, 2, "--duration inf"),
    (["sim", "serve", "--duration", "-1"], {}, 2, "--duration -1"),
    (["sim", "serve", "--duration", "0"], {}, 2, "--duration 0"),
    (["sim", "serve", "--host", "banana.invalid"], {}, 2, "--host 'banana.invalid'"),
    (["sim", "serve", "--host", ""], {}, 2, "--host"),
    (["sim", "serve", "--eeprom", "binary.bin"], {}, 2, "not a text file"),
    (["sim", "serve", "--eeprom", "wrong.json"], {}, 2, "not a cfrl-sim-eeprom file"),
    (["sim", "serve", "--eeprom", "adir"], {}, 2, "is a folder"),
    (["sim", "serve", "--eeprom", "/dev/full"], {}, 2, "not a regular file"),
    (["sim", "serve", "--eeprom", "/proc/x.json"], {}, 2, "cannot be written"),
    (["sim", "serve", "--eeprom", "deep.json"], {}, 2, "larger than"),
    (["sim", "serve", "--live", "0"], {}, 2, "--live"),
    # gains check and robustness
    (["gains", "check", "v1", "--seed", "-1"], {}, 2, "--seed -1"),
    (["gains", "check", "v1", "--seed", str(2**32)], {}, 2, f"--seed {2**32}"),
    (["robustness", "--policy", "v1", "--magnitudes", "0:1e9:1e-9"], {}, 2, "more than 1000 points"),
    (["robustness", "--policy", "v1", "--magnitudes", "0:1e308:1e-308"], {}, 2, "more than 1000 points"),
    # sim:// options the driver used to meet only after loading (exit 4 then)
    (_connect("sim://?eeprom=/dev/full"), {}, 2, "not a regular file"),
    (_connect("sim://?eeprom=/dev/zero"), {}, 2, "not a regular file"),
    (_connect("sim://?eeprom=binary.bin"), {}, 2, "not a text file"),
    (_connect("sim://?eeprom=wrong.json"), {}, 2, "not a cfrl-sim-eeprom file"),
    (_connect("sim://?eeprom=eeprom_dup.json"), {}, 2, "'params' appears twice"),
    (_connect("sim://?eeprom=eeprom_huge.json"), {}, 2, "larger than"),
    (_connect("sim://?eeprom=adir"), {}, 2, "is a folder"),
    (_connect("sim://?eeprom=/proc/x.json"), {}, 2, "cannot be written"),
    (_connect("sim://?eeprom=binary.bin/e.json"), {}, 2, "is not a folder"),
    (_connect("sim://?model=banana"), {}, 2, "unknown model 'banana'"),
    (_connect("sim://?seed=-1"), {}, 2, "seed=-1"),
    (_connect(f"sim://?seed={2**32}"), {}, 2, f"seed={2**32}"),
    (_connect("sim://?estimate_error=binary.bin"), {}, 2, "not a readable track"),
    (_connect("sim://?deck=flow&deck=none"), {}, 2, "deck is given twice"),
    (_connect("sim://?seed=1&seed=1"), {}, 2, "seed is given twice"),
    (["params", "pull", "--uri", "sim://?eeprom=binary.bin"], {}, 2, "not a text file"),
    (["fly", "helix", "--uri", "sim://?model=banana"], {}, 2, "unknown model 'banana'"),
    # malformed URIs are bad input; a well-formed one nothing answers stays exit 4 (not here)
    (_connect("banana"), {}, 2, "'banana' is not a well-formed URI"),
    (_connect("udp://banana:xyz"), {}, 2, "is not a well-formed URI"),
    (_connect("udp://127.0.0.1:99999"), {}, 2, "is not a well-formed URI"),
    (_connect("udp://:19850"), {}, 2, "is not a well-formed URI"),
    (_connect("radio://0/200/2M"), {}, 2, "channel '200'"),
    (_connect("radio://0/80/3M"), {}, 2, "data rate '3M'"),
    (["fly", "helix", "--uri", "banana"], {}, 2, "'banana' is not a well-formed URI"),
    (["connect"], {"CFRL_URI": "udp://banana:xyz"}, 2, "is not a well-formed URI"),
    # --live
    (["fly", "helix", "--live", "0"], {}, 2, "--live"),
    (["fly", "helix", "--live", "-1"], {}, 2, "--live"),
    (["fly", "step", "--live", "70000"], {}, 2, "--live"),
    (["hover", "--policy", "v1", "--live", "-5"], {}, 2, "--live"),
]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("argv,env,code,words", CASES, ids=[" ".join(c[0]) + "".join(
    f" {k}={v}" for k, v in c[1].items()) for c in CASES])
def test_hostile_input_is_one_line_and_changes_nothing(
        work: Path, argv: list[str], env: dict[str, str], code: int, words: str,
        capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    for k, v in env.items():
        monkeypatch.setenv(k, str(work / v) if (work / v).exists() else v)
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


@pytest.fixture
def taken_port() -> Iterator[int]:
    """A TCP port something is listening on."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        yield s.getsockname()[1]


@pytest.mark.timeout(60)
@pytest.mark.parametrize("argv", [["fly", "helix"], ["fly", "step"], ["hover", "--policy", "v1"],
                                  ["sim", "serve", "--port", "0", "--duration", "5"]],
                         ids=["fly helix", "fly step", "hover", "sim serve"])
def test_a_taken_live_port_is_refused_before_the_live_view_is_announced(
        work: Path, taken_port: int, argv: list[str], capsys: pytest.CaptureFixture) -> None:
    before = _state(work)
    capsys.readouterr()
    rc = run([*argv, "--live", str(taken_port)])
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, out, err)
    assert "live view:" not in out and not out.strip(), out  # nothing announced, nothing flown
    assert len(lines) == 1 and f"127.0.0.1:{taken_port}" in lines[0], err
    assert "Traceback" not in err
    assert _state(work) == before
