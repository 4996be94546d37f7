"""A tour of every command and option of ``cfrl --help`` with hostile values (issue 25).

The commands and their options are read from the CLI itself (typer's click tree), so an option
added later is toured without a word here.  Each numeric option (a number, or a tuple of them)
gets non-finite (``nan``, ``inf``, ``-inf``), negative (``-1``) and huge (``1e300``, a
5000-digit integer) values; each path option, and each text option whose help says it takes a
file or a folder, gets what its kind can be handed wrongly: a binary file, a folder, a JSON file
nested 100 000 deep, a missing file (inputs), a folder, a device or a place nothing can be
written (outputs).  Every other option of the command gets a valid value (``VALID``), so the
toured one is the only bad input.

Each case must exit 2 (README, "Exit codes": bad input, refused before a drone is connected, a
flight flown or a model trained), print exactly one line on stderr that names the option or the
path, no traceback and nothing on stdout, write nothing in the working folder or the policies
folder, never open a link (checks come before connecting) and end within ``CASE_TIMEOUT_S``.

The expected outcome comes from what the input is, not from the code under test; the few values
an option's help makes valid are in ``ALLOWED``, each with its reason.
"""

from __future__ import annotations

import os
import re
import resource
import shutil
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import typer.main
from workdir_kit import tree_state

from cfrl.cli.main import app, run

REPO_POLICIES = Path(__file__).resolve().parents[2] / "policies"
REAL_FLIGHTS = Path(os.environ.get("CFRL_REAL_FLIGHTS", "/work/shared/data/real_flights"))
NANOBENCH = REAL_FLIGHTS / "nanobench_B5_helix_fast_rep1.csv"
FLIGHT = "flight.csv"
"""The valid real flight of the cases: the first 6 s of a NanoBench one, copied into the
working folder (a whole flight takes seconds to read; the cases need only a valid one)."""
DEEP = 100_000
DIGITS = "1" * 5000
CASE_TIMEOUT_S = 20
"""A refusal takes milliseconds; a case near this limit has started the work it should refuse."""
MEMORY_BUDGET_MIB = 512
"""How far one case may raise the process's peak memory (a refusal needs next to nothing)."""

# the hostile values, by label (the label is the last part of a case's id)
NUMBERS = {"nan": "nan", "inf": "inf", "-inf": "-inf", "-1": "-1", "1e300": "1e300",
           "5000digits": DIGITS,
           # huge and still an integer (1e300 is not one, 5000 digits are past Python's limit):
           # what an integer option's own checks must bound
           "1e18": "1" + "0" * 18}
PATHS = {"binary": "binary.bin", "folder": "adir", "deep": "deep.json", "missing": "missing.json",
         "unwritable": "/proc/cfrl-tour", "device": "/dev/full", "file": "binary.bin"}
# what each kind of path option is handed
KIND_VALUES = {
    "number": tuple(NUMBERS),
    "input": ("binary", "folder", "deep", "missing"),  # a file (or folder) the command reads
    "name": ("binary", "folder", "deep", "missing"),  # a name, or a file or folder in its place
    "output": ("folder", "device", "unwritable"),  # a file the command writes
    "output folder": ("file", "unwritable"),  # a folder the command writes files into
    # read, then written; not "missing": its --help default (.cfrl/sim_eeprom.json) need not
    # exist, a missing file starts empty
    "read-write": ("binary", "folder", "deep", "device", "unwritable"),
}

# Valid values of the options and arguments a command needs (or that keep a case short: a
# server that stops by itself, on a port of its own), by option or argument name.  The toured
# option's own entry is replaced by the hostile value.
VALID: dict[str, dict[str, list[str]]] = {
    "compare-logs": {"logs": ["a.mcap", "b.mcap"]},
    "hover": {"--policy": ["v1"]},
    "tune": {"--sim": []},
    "robustness": {"--policy": ["v1"]},
    "sim serve": {"--port": ["0"], "--duration": ["5"]},
    "sim replay": {"log": [FLIGHT]},
    "sim calibrate": {"logs": [FLIGHT]},
    "logs info": {"file": ["a.mcap"]},
    "logs check": {"file": ["a.mcap"]},
    "logs export": {"file": ["a.mcap"], "--csv": []},
    "logs import": {"file": [FLIGHT]},
    "params push": {"gainset": ["v1"]},
    "params diff": {"gainset": ["v1"]},
    "params import": {"path": ["cf.yaml"]},
    "gains trim": {"--model": ["nanobench-cf21-fwcal"]},
    "gains show": {"version": ["v1"]},
    "gains check": {"version": ["v1"]},
    "policies show": {"version": ["v1"]},
    "policies reproduce": {"version": ["v1"]},
    "policies export": {"version": ["v5"], "--onboard": ["app"]},  # low-level: the only kind that exports
    "fleet status": {"--fleet": ["fleet.yaml"]},
    "fleet land": {"--fleet": ["fleet.yaml"]},
    "fleet params push": {"gainset": ["v1"], "--fleet": ["fleet.yaml"]},
    "fleet fly helix": {"--fleet": ["fleet.yaml"]},
    "fleet fly step": {"--fleet": ["fleet.yaml"]},
    "fleet hover": {"--fleet": ["fleet.yaml"], "--policy": ["v1"]},
}
# What an option needs beside it when its help says "with --X" or "after --X" (and one whose
# help names a value of another option: "switching: ...").
NEEDS_VALUE = {"--model": ["cf2x"], "--disturbance": ["switching"], "--drones": ["2"]}
NEEDS_EXTRA = {("train hover", "--switch-every"): ["--disturbance", "switching"],
               ("train hover", "--switch-order"): ["--disturbance", "switching"]}

# (command, option[.position], label): why the hostile value is a valid one there.
ALLOWED: dict[tuple[str, str, str], str] = {
    ("hover", "--target.x", "-1"): "'Hover point x y z, m': x is a place in the room, either side",
    ("hover", "--target.y", "-1"): "'Hover point x y z, m': y is a place in the room, either side",
    ("fleet hover", "--target.x", "-1"): "'Hover point x y z, m': x is a place in the room, either side",
    ("fleet hover", "--target.y", "-1"): "'Hover point x y z, m': y is a place in the room, either side",
    ("eval hover", "--start.x", "-1"): "'Start x y z, m': x is a place, either side of the origin",
    ("eval hover", "--start.y", "-1"): "'Start x y z, m': y is a place, either side of the origin",
    ("robustness", "--workers", "1e18"): "'at most one per policy and axis is started': a larger "
                                         "count starts no more processes",
}


def _leaves(cmd: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[str, Any]]:
    sub = getattr(cmd, "commands", None)
    if sub is None:
        yield " ".join(path), cmd
        return
    for name, c in sub.items():
        yield from _leaves(c, (*path, name))


ROOT = typer.main.get_command(app)
COMMANDS = dict(_leaves(ROOT))
"""Every command of ``cfrl --help``, by its words: ``fly helix`` → its click command."""

_NUMERIC = (int, float)
_NAMED_FILE = re.compile(r"\ba (JSON/YAML |gains )?file\b|\b(a|version|its) folder\b")
_WRITES = re.compile(r"\b(write|writes|copy)\b", re.I)
_OUTPUT_NAMES = {"--out", "--plot", "--log"}  # the README: "Every output path (--out, --plot, --log …)"


def _kind(command: str, p: Any) -> str | None:
    """What a parameter holds, from its type and its help: None for a flag or plain text."""
    if getattr(p, "is_flag", False):
        return None
    desc = p.type_descriptor
    ann = desc.annotation
    inner = getattr(ann, "__args__", (ann,))
    if all(isinstance(a, type) and issubclass(a, _NUMERIC) and a is not bool for a in inner):
        return "number"
    help_text = p.help or ""
    if desc.is_path or Path in inner:
        if (command, p.opts[0]) == ("sim serve", "--eeprom"):
            return "read-write"  # the simulated drone's EEPROM: loaded, then written on persist
        if set(p.opts) & _OUTPUT_NAMES or _WRITES.search(help_text):
            return "output folder" if re.search(r"\bfolder\b", help_text, re.I) else "output"
        return "input"
    if str in inner and _NAMED_FILE.search(help_text):
        return "name"
    return None


@dataclass(frozen=True)
class Case:
    command: str
    option: str  # the option (or argument) name, with ".x" for a tuple's position
    label: str
    argv: tuple[str, ...]
    value: str  # the hostile text

    @property
    def id(self) -> str:
        return f"{self.command.replace(' ', '-')}--{self.option.lstrip('-')}-{self.label}"


def _emit(p: Any, tokens: list[str]) -> list[str]:
    if p.param_type_name == "argument":
        return list(tokens)
    if not tokens:
        return [p.opts[0]]  # a flag
    if p.multiple:
        return [w for t in tokens for w in (p.opts[0], t)]
    return [p.opts[0], *tokens]


def _needs(command: str, p: Any) -> list[str]:
    if p is None:
        return []
    out = list(NEEDS_EXTRA.get((command, p.opts[0]), []))
    for flag in re.findall(r"\b(?:with|after) (--[a-z][\w-]*)", p.help or "", re.I):
        out += [flag, *NEEDS_VALUE.get(flag, [])]
    return out


def _argv(command: str, toured: Any, bad: list[str]) -> list[str]:
    valid = VALID.get(command, {})
    argv = command.split() + _needs(command, toured)
    for p in COMMANDS[command].params:
        key = p.opts[0] if p.param_type_name == "option" else p.name
        if p is toured:
            # a list keeps its valid values, after the bad one (read first: refused at once)
            many = p.multiple or p.nargs == -1
            argv += _emit(p, bad + (valid.get(key, []) if many else []))
        elif key in valid:
            argv += _emit(p, valid[key])
    return argv


def _cases(allowed: dict[tuple[str, str, str], str]) -> list[Case]:
    cases = []
    for command, cmd in COMMANDS.items():
        for p in cmd.params:
            kind = _kind(command, p)
            if kind is None:
                continue
            name = p.opts[0] if p.param_type_name == "option" else (p.metavar or p.name.upper())
            positions = p.nargs if p.nargs > 1 else 1
            for label in KIND_VALUES[kind]:
                value = NUMBERS[label] if kind == "number" else PATHS[label]
                for i in range(positions):
                    option = name if positions == 1 else f"{name}.{'xyz'[i] if positions == 3 else i}"
                    if (command, option, label) in allowed:
                        continue
                    bad = ["1"] * positions
                    bad[i] = value
                    cases.append(Case(command, option, label, tuple(_argv(command, p, bad)), value))
    return cases


CASES = _cases(ALLOWED)


def make_work(w: Path, policies: Path) -> None:
    """The working folder ``w``: the hostile files, the valid inputs the commands need and two
    short logs; ``policies``: a copy of the shipped ones (a defect would write there, not in the
    repository)."""
    binary = bytes(range(256)) * 4
    (w / "binary.bin").write_bytes(binary)
    (w / "adir").mkdir()
    (w / "deep.json").write_text("[" * DEEP + "]" * DEEP)
    (w / "cf.yaml").write_text("type: persistent_param_state\nversion: '1'\nparams:\n  ctrlMel.kp_xy: "
                               "{is_stored: true, default_value: 0.4, stored_value: 0.5}\n")
    (w / "fleet.yaml").write_text("drones:\n"
                                  "  - {name: a, uri: 'sim://?seed=1', initial_position: [0, 0, 0]}\n"
                                  "  - {name: b, uri: 'sim://?seed=2', initial_position: [1, 0, 0]}\n")
    (w / "empty.toml").write_text("")
    shutil.copytree(REPO_POLICIES, policies)
    rows = NANOBENCH.read_text().splitlines(keepends=True)
    (w / FLIGHT).write_text("".join(rows[:601]))  # 100 Hz: the header and 6 s (take-off at 2 s)
    (w / "short.csv").write_text("".join(rows[:501]))
    for name, csv in (("a", FLIGHT), ("b", "short.csv")):  # two flight logs, both real
        assert run(["logs", "import", csv, "--out", f"{name}.mcap", "--json"]) == 0
    (w / "short.csv").unlink()


def _stats(root: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``root`` with its size and modification time, every folder by name (a
    probe file made and removed, to see that a folder is writable, changes only the folder's
    time): cheap enough for every case; the policies' 7 MB are hashed once, at the end."""
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) if p.is_file() else (0, 0)
            for p in sorted(root.rglob("*"))}


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """The working folder (the current one, the simulator's EEPROM in it); the policies folder
    beside it."""
    top = tmp_path_factory.mktemp("tour")
    w, policies = top / "work", top / "policies"
    w.mkdir()
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(w)
        mp.setenv("CFRL_POLICIES", str(policies))
        mp.setenv("CFRL_SIM_EEPROM", str(w / "eeprom.json"))
        mp.setenv("CFRL_CONFIG", str(w / "empty.toml"))
        mp.delenv("CFRL_URI", raising=False)
        # typer builds the click tree anew on every call (46 ms here): once per process for a
        # user, 600 times for the tour, so the tour's calls share the tree it was read from
        real = typer.main.get_command
        mp.setattr(typer.main, "get_command", lambda t: ROOT if t is app else real(t))
        make_work(w, policies)
        shipped = tree_state(policies)
        yield w
        assert tree_state(policies) == shipped  # no case wrote a version or a model


class Connected(Exception):
    """A link was opened: the case was not refused before connecting."""


@pytest.fixture
def no_link(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Every link cfrl opens goes through cflib's ``Crazyflie.open_link``: here it records the
    URI and fails, so a case that would connect (and fly) shows as such at once."""
    from cflib.crazyflie import Crazyflie

    opened: list[str] = []

    def open_link(self: Any, uri: str) -> None:
        opened.append(uri)
        raise Connected(uri)

    monkeypatch.setattr(Crazyflie, "open_link", open_link)
    return opened


def _peak_mib() -> float:
    """The process's peak memory so far, MiB: it only grows, so its growth over a case bounds
    what the case took beyond the earlier peak."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux


def _names(case: Case) -> list[str]:
    """The words the one line may name the bad input by: the option (``--max-rmse``,
    ``max_rmse``, ``max rmse``) or, for a path, the path as given."""
    stem = case.option.split(".")[0].lstrip("-").lower()
    words = [stem, stem.replace("-", "_"), stem.replace("-", " ")]
    return words + ([case.value] if case.label in PATHS else [])


@pytest.mark.timeout(CASE_TIMEOUT_S, func_only=True)  # the case itself, not the working folder's setup
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_value_is_refused_in_one_line(work: Path, case: Case, no_link: list[str],
                                              capsys: pytest.CaptureFixture) -> None:
    policies = work.parent / "policies"
    before = tree_state(work), _stats(policies)
    peak = _peak_mib()
    capsys.readouterr()
    rc = run(list(case.argv))
    out, err = capsys.readouterr()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert not no_link, f"connected to {no_link} before refusing"
    assert rc == 2, (rc, err[-2000:])
    assert len(lines) == 1, err[-2000:]
    assert "Traceback" not in err and lines[0].startswith("error:"), err[-2000:]
    assert any(w.lower() in lines[0].lower() for w in _names(case)), lines[0][:500]
    assert len(lines[0]) < 1000, lines[0][:500]  # a 5000-digit value is not echoed whole
    assert not out.strip(), out[-2000:]
    assert (tree_state(work), _stats(policies)) == before  # nothing written, nothing changed
    assert _peak_mib() - peak < MEMORY_BUDGET_MIB


def test_the_tour_covers_every_command_and_kind() -> None:
    """Every command with an option of a toured kind is toured, and the table of valid values
    names only commands and options that exist (so it cannot go stale unnoticed)."""
    toured = {c.command for c in CASES}
    with_kinds = {name for name, cmd in COMMANDS.items() if any(_kind(name, p) for p in cmd.params)}
    assert toured == with_kinds
    assert {c.label for c in CASES} == set(NUMBERS) | set(PATHS)
    for command, values in VALID.items():
        keys = {p.opts[0] if p.param_type_name == "option" else p.name for p in COMMANDS[command].params}
        assert set(values) <= keys, (command, set(values) - keys)
    every = {(c.command, c.option, c.label) for c in _cases({})}
    assert set(ALLOWED) <= every  # each entry still spares a case the tour would make


@pytest.mark.parametrize("command", sorted(VALID), ids=lambda c: c.replace(" ", "-"))
def test_the_valid_values_parse(work: Path, command: str) -> None:
    """The valid values alone parse: every required option and argument is given, so a case
    is refused for its toured value, not for a missing one (parsing only; nothing runs)."""
    argv = _argv(command, None, [])
    COMMANDS[command].make_context(command, argv[len(command.split()):])

