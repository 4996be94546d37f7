"""``--live [PORT]``: the port may be left out (8765), as the examples in docs/commands.md use it.

Parsed by the real commands (no flight: ``make_context`` parses and converts only), so a typer
upgrade that changes how an option's value is read shows here.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
import typer.main

from cfrl.cli.live_opt import DEFAULT_LIVE_PORT, fill_bare_live
from cfrl.cli.main import app

# (command, the options it requires, another option of it and the value that option parses to)
COMMANDS = [
    (["fly", "helix"], [], ["--uri", "udp://127.0.0.1:19851"], ("uri", "udp://127.0.0.1:19851")),
    (["fly", "step"], [], ["--log"], ("log", True)),
    (["hover"], ["--policy", "v1"], ["--log"], ("log", True)),
    (["sim", "serve"], [], ["--deck", "lighthouse"], ("deck", "lighthouse")),
    (["fleet", "fly", "helix"], ["--fleet", "crazyflies.yaml"], ["--log"], ("log", True)),
    (["fleet", "fly", "step"], ["--fleet", "crazyflies.yaml"], ["--json"], ("json_out", True)),
    (["fleet", "hover"], ["--fleet", "crazyflies.yaml", "--policy", "v1"], ["--log"], ("log", True)),
]
IDS = [" ".join(c[0]) for c in COMMANDS]


def _parsed(path: list[str], args: list[str]) -> dict:
    cmd = typer.main.get_command(app)
    for name in path:
        cmd = cmd.commands[name]  # type: ignore[attr-defined]
    return cmd.make_context(" ".join(path), list(args)).params


@pytest.mark.parametrize(("path", "required", "other", "parsed"), COMMANDS, ids=IDS)
@pytest.mark.parametrize(("given", "port"), [
    ([], None),
    (["--live"], DEFAULT_LIVE_PORT),
    (["--live", "9000"], 9000),
    (["--live=9001"], 9001),
])
def test_live_port_is_optional(path, required, other, parsed, given, port):
    assert _parsed(path, required + given)["live_port"] == port


@pytest.mark.parametrize(("path", "required", "other", "parsed"), COMMANDS, ids=IDS)
def test_bare_live_before_another_option_keeps_that_option(path, required, other, parsed):
    params = _parsed(path, required + ["--live"] + other)
    assert params["live_port"] == DEFAULT_LIVE_PORT
    assert params[parsed[0]] == parsed[1]


def test_fill_bare_live_follows_clicks_optional_value_rule():
    assert fill_bare_live(["--live"]) == [f"--live={DEFAULT_LIVE_PORT}"]
    assert fill_bare_live(["--live", "-"]) == ["--live", "-"]  # "-" alone is a value to click
    assert fill_bare_live(["--", "--live"]) == ["--", "--live"]  # after "--" nothing is an option


def test_cli_imports_without_deprecation_warnings():
    # typer warns (DeprecationWarning) on options it no longer supports, such as flag_value.
    run = subprocess.run([sys.executable, "-W", "error::DeprecationWarning", "-c",
                          "import cfrl.cli.main"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
