"""The option conventions of ``docs/commands.md`` hold across the whole CLI (issue 26): one
meaning per option, read from the CLI's own click tree, so a new command that drifts fails."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import typer.main

from cfrl.cli.main import app

ROOT = typer.main.get_command(app)


def _leaves(cmd: Any, path: tuple[str, ...] = ()) -> Iterator[tuple[str, Any]]:
    sub = getattr(cmd, "commands", None)
    if sub is None:
        yield " ".join(path), cmd
        return
    for name, c in sub.items():
        yield from _leaves(c, (*path, name))


COMMANDS = dict(_leaves(ROOT))


def _option(cmd: Any, name: str) -> Any:
    return next((p for p in cmd.params if p.param_type_name == "option" and name in p.opts), None)


def _kind(p: Any) -> str:
    """``int``, ``float``, ``str``, ``Path`` …: the parameter's annotation, Optional removed."""
    ann = p.type_descriptor.annotation
    inner = [a for a in getattr(ann, "__args__", (ann,)) if a is not type(None)]
    return "|".join(sorted(getattr(a, "__name__", str(a)) for a in inner))


def _with(name: str) -> dict[str, Any]:
    return {c: o for c, cmd in COMMANDS.items() if (o := _option(cmd, name)) is not None}


def test_json_is_a_flag_everywhere() -> None:
    found = _with("--json")
    assert len(found) > 25
    assert all(o.is_flag for o in found.values()), [c for c, o in found.items() if not o.is_flag]


def test_log_is_a_flag_with_an_optional_path_except_in_replay() -> None:
    found = _with("--log")
    assert set(found) == {"fly helix", "fly step", "hover", "fleet fly helix", "fleet fly step",
                          "fleet hover", "sim fly helix", "sim replay"}
    for c, o in found.items():
        if c == "sim replay":
            # its positional LOG is the real flight: the written log's path must follow --log
            assert not o.is_flag
            continue
        assert o.is_flag, c
        args = [p for p in COMMANDS[c].params if p.param_type_name == "argument"]
        assert [a.name for a in args] == ["log_path"] and not args[0].required, c


def test_live_takes_an_optional_port_wherever_a_flight_streams() -> None:
    from cfrl.cli.live_opt import LiveCommand

    found = _with("--live")
    assert set(found) == {"fly helix", "fly step", "hover", "fleet fly helix", "fleet fly step",
                          "fleet hover", "sim serve"}
    for c, o in found.items():
        # a bare --live means the default port only where the command fills it in (LiveCommand)
        assert isinstance(COMMANDS[c], LiveCommand), c
        assert not o.is_flag and _kind(o) == "int" and o.default is None, c


def test_gains_takes_a_set_and_positional_sets_are_the_commands_object() -> None:
    for c, o in _with("--gains").items():
        assert not o.is_flag and _kind(o) == "str", c
    positional = {c for c, cmd in COMMANDS.items()
                  for p in cmd.params if p.param_type_name == "argument" and p.name in ("gainset", "version")}
    assert positional == {"params push", "params diff", "fleet params push", "gains show", "gains check",
                          "policies show", "policies export", "policies reproduce"}
    assert not positional & set(_with("--gains"))


def test_steps_members_model_seed_and_uri_each_mean_one_thing() -> None:
    steps = _with("--steps")
    assert set(steps) == {"eval hover", "robustness"}
    assert all(_kind(o) == "int" for o in steps.values())
    assert set(_with("--max-steps")) <= set(steps)  # only as the older name of --steps
    members = _with("--members")
    assert set(members) == {"gains check", "train hover", "eval hover"}
    assert all(_kind(o) == "int" for o in members.values())
    for name, kind in (("--model", "str"), ("--seed", "int"), ("--uri", "str")):
        found = _with(name)
        assert found and all(_kind(o) == kind and not o.is_flag for o in found.values()), \
            {c: _kind(o) for c, o in found.items()}
