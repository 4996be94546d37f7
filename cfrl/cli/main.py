"""The ``cfrl`` command line: one typer app, sub-apps registered from small modules.

Errors are caught once, here: a :class:`~cfrl.errors.CfrlError` prints one red line and
exits with its ``exit_code``; Ctrl-C outside a flight exits 130 ("interrupted; nothing
written": versions, outputs, imported and simulated logs are written to a temporary file and
renamed into place when whole, so nothing half-written is left); a flight catches Ctrl-C
itself, lands, keeps its streamed log and exits 6.  cflib's own logging is silenced
(its errors reach the user as cfrl's one line) unless ``--verbose`` asks for it.
"""

from __future__ import annotations

import importlib
import logging
import sys

import typer
from rich.markup import escape

from cfrl import __version__
from cfrl.cli import help_style
from cfrl.cli.render import err_console
from cfrl.errors import CfrlError

help_style.apply()

app = typer.Typer(
    name="cfrl",
    help="Crazyflie 2.x operations: tune the Mellinger with TD3, push gains, fly tests, "
    "fly learned policies, record and compare flights. With no drone, sim:// is a "
    "simulated Crazyflie behind the real cflib.",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)

# (module under cfrl.cli, sub-command name or None for top-level commands registered by
# the module's ``register(app)``)
_SUBAPPS: list[tuple[str, str | None]] = [
    ("sim_cmd", "sim"),
    ("logs_cmd", "logs"),
    ("compare_cmd", None),
    ("connect_cmd", None),
    ("params_cmd", "params"),
    ("fly_cmd", "fly"),
    ("hover_cmd", None),
    ("tune_cmd", None),
    ("tune_cmd", "gains"),
    ("train_cmd", "train"),
    ("eval_cmd", "eval"),
    ("policies_cmd", "policies"),
    ("robustness_cmd", None),
    ("fleet_cmd", "fleet"),
]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"cfrl {__version__}")
        raise typer.Exit()


_ROOT_LEVEL: list[int] = []


def configure_logging(verbose: bool) -> None:
    """cflib logs a link failure with its traceback through ``logging``; Python's last-resort
    handler would print it above cfrl's own line.  Unless ``verbose``, cflib's logger gets a
    null handler (its errors reach the user as cfrl's one line; cfrl's own warnings still
    print); with ``verbose`` everything from INFO on goes to stderr with its full text."""
    root, cflib_log = logging.getLogger(), logging.getLogger("cflib")
    for lg in (root, cflib_log):
        for h in list(lg.handlers):
            if getattr(h, "_cfrl", False):
                lg.removeHandler(h)
    if _ROOT_LEVEL:
        root.setLevel(_ROOT_LEVEL.pop())
    if verbose:
        handler: logging.Handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        _ROOT_LEVEL.append(root.level)
        root.setLevel(logging.INFO)
        target = root
    else:
        handler = logging.NullHandler()
        target = cflib_log
    handler._cfrl = True  # type: ignore[attr-defined]
    target.addHandler(handler)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
    verbose: bool = typer.Option(False, "--verbose", "-v",
                                 help="Show cflib's and cfrl's log messages (full error texts) on stderr."),
) -> None:
    """cfrl: classical control and reinforcement learning for the Crazyflie 2.x."""
    configure_logging(verbose)


for _mod, _name in _SUBAPPS:
    _m = importlib.import_module(f"cfrl.cli.{_mod}")
    if _name is None:
        _m.register(app)
    else:
        app.add_typer(_m.app, name=_name)


INTERRUPTED = 130
"""Exit code of Ctrl-C outside a flight (128 + SIGINT, as shells report it)."""


def _interrupted() -> int:
    err_console.print("[bold red]interrupted;[/] nothing written", highlight=False)
    return INTERRUPTED


def _was_interrupt(exc: BaseException) -> bool:
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


def normalize_argv(argv: list[str]) -> list[str]:
    """``--log=PATH`` as ``--log PATH``: ``--log`` is a flag with an optional path after it."""
    out: list[str] = []
    for a in argv:
        if a.startswith("--log=") and a != "--log=":
            out += ["--log", a[len("--log="):]]
        else:
            out.append(a)
    return out


def _usage_line(exc: Exception) -> str:
    """A usage error (unknown option, missing argument, bad value) as one line with the help
    command to try."""
    ctx = getattr(exc, "ctx", None)
    path = getattr(ctx, "command_path", None) or "cfrl"
    return f"{exc.format_message()} (see `{path} --help`)"  # type: ignore[attr-defined]


def run(argv: list[str] | None = None) -> int:
    """Run the CLI with ``argv``; return the exit code (used by ``main`` and by tests).

    Every failure ends here as one line on stderr and a documented exit code (README, "Exit
    codes"): usage errors 2 as typer gives them, :class:`~cfrl.errors.CfrlError` its own
    ``exit_code``, Ctrl-C 130.
    """
    args = normalize_argv(list(sys.argv[1:] if argv is None else argv))
    try:
        code = app(args=args, prog_name="cfrl", standalone_mode=False)
    except SystemExit as exc:  # a command that exits on its own (typer.Exit inside callbacks)
        code = exc.code
        code = code if isinstance(code, int) else (0 if code is None else 1)
        if code == INTERRUPTED and _was_interrupt(exc):
            return _interrupted()
        return code
    except CfrlError as exc:
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False)
        return exc.exit_code
    except KeyboardInterrupt:
        return _interrupted()
    except Exception as exc:
        if hasattr(exc, "format_message") and isinstance(getattr(exc, "exit_code", None), int):
            if not str(exc.format_message()).strip():  # no_args_is_help: the help is printed
                return int(exc.exit_code)  # type: ignore[attr-defined]
            err_console.print(f"[bold red]error:[/] {escape(_usage_line(exc))}", highlight=False)
            return int(exc.exit_code)  # type: ignore[attr-defined]
        if type(exc).__name__ == "Abort":  # typer's Abort (end of input at a prompt)
            err_console.print("[bold red]aborted[/]", highlight=False)
            return 1
        raise
    if code == INTERRUPTED:  # typer turned Ctrl-C into a plain exit code 130
        return _interrupted()
    return code if isinstance(code, int) else 0


def main() -> None:
    """Console-script entry point."""
    code = run(sys.argv[1:])
    from cfrl.cli import sim_serve_cmd

    if sim_serve_cmd.FAST_EXIT:
        # a stopped `sim serve` has printed and closed everything: skip the interpreter's
        # teardown of every module (over a second on a loaded 2-core host), so the process is
        # gone within 2 s of SIGTERM
        import logging
        import os

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    if code == INTERRUPTED:
        # Every job has cleaned up by now ("nothing written").  Leave without the interpreter's
        # teardown: a Ctrl-C that landed inside a library's C-level import or exec marks the
        # interrupt as unhandled in CPython, whose finalisation then kills the process with
        # SIGINT (exit -2 instead of 130) or waits on threads the interrupt left behind.
        import logging
        import os

        logging.shutdown()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    main()
