"""Options shared by ``fly``, ``hover`` (and ``sim serve``): ``--live [PORT]``, ``--log-config FILE``."""

from __future__ import annotations

import re
from typing import Any

import typer
from typer.core import TyperCommand

DEFAULT_LIVE_PORT = 8765
# a negative number as Python reads one (-1, -1.5, -.5, -1e300, -inf, -nan): the value of
# --live, refused as a port, not a bare --live followed by an unknown option "-i"
_NUMBER = re.compile(r"-(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|-(inf|infinity|nan)", re.IGNORECASE)
LIVE_HELP = (f"Stream the flight to Foxglove while it flies: a WebSocket server on PORT "
             f"(default {DEFAULT_LIVE_PORT}); in Foxglove, open connection ws://127.0.0.1:PORT.")


def live_option() -> Any:
    """``--live`` alone means port 8765; ``--live 9000`` picks the port (the command must be
    registered with ``cls=LiveCommand``, which supplies the port when none is given)."""
    return typer.Option(None, "--live", help=LIVE_HELP, metavar="[PORT]", show_default=False,
                        min=1, max=65535)


def fill_bare_live(args: list[str]) -> list[str]:
    """``args`` with a bare ``--live`` (last, or followed by another option) written as
    ``--live=8765``.  That is click's rule for an option whose value may be left out: the next
    word is the value unless it starts with ``-`` and is more than ``-``; after ``--`` nothing
    is an option.  A negative number (``--live -1``) is kept as the value, to be refused as a
    port rather than taken for an unknown option."""
    out: list[str] = []
    for i, word in enumerate(args):
        if word == "--":
            return out + args[i:]
        nxt = args[i + 1] if i + 1 < len(args) else None
        if word == "--live" and (nxt is None or (nxt.startswith("-") and len(nxt) > 1
                                                 and not _NUMBER.fullmatch(nxt))):
            word = f"--live={DEFAULT_LIVE_PORT}"
        out.append(word)
    return out


class LiveCommand(TyperCommand):
    """A command with a ``--live [PORT]`` option.

    Typer no longer takes click's ``is_flag=False, flag_value=…`` (an option whose value may
    be left out: deprecated, and ignored since 0.2x, so a bare ``--live`` ate the next word or
    failed), so the default port is filled in before parsing instead."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        return super().parse_args(ctx, fill_bare_live(list(args)))


def announce_live(port: int | None, quiet: bool) -> None:
    """Say where to point Foxglove before the flight starts; first refuse (ConfigError) a
    port the live view could not listen on, so no "live view" line comes before the error."""
    if port is None:
        return
    from cfrl.services.live_view import check_live_port

    check_live_port(port)
    print_live(port, quiet)


def print_live(port: int | None, quiet: bool) -> None:
    """The "live view" line (for a view already listening on ``port``)."""
    if port is not None and not quiet:
        from cfrl.cli.render import console

        console.print(f"live view: ws://127.0.0.1:{port} (Foxglove: Open connection, Foxglove WebSocket)",
                      highlight=False, markup=False)


LOG_CONFIG_HELP = ("A cfclient log configuration (JSON, as cfclient saves it); its block is logged "
                   "too, as /cf/log/<name>. Repeat for several.")


def log_config_option() -> Any:
    """``--log-config FILE`` (repeatable)."""
    return typer.Option(None, "--log-config", help=LOG_CONFIG_HELP, metavar="FILE", show_default=False)
