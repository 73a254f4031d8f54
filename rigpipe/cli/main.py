"""The ``rigpipe`` command.

Each command group lives in its own module under ``rigpipe.cli`` and exposes a
``register(app)`` function; this module only assembles them and maps errors to
exit codes (README "Command line conventions"):

- :class:`rigpipe.errors.InputError` -> ``error: ...`` (one line) on stderr, exit 2;
- a usage mistake (unknown command or option, missing or bad option value) -> the
  same ``error: ...`` line plus ``try 'rigpipe CMD --help'``, exit 2;
- ``rigpipe`` (or a command group) with no arguments -> its help (stdout, as typer prints it), exit 2;
- ``typer.Exit(n)`` raised by a command (e.g. ``compare``'s 3 = a tolerance failed) -> exit n;
- anything else -> ``internal error: ...``, exit 1 (traceback only with RIGPIPE_DEBUG=1).

The app runs with ``standalone_mode=False`` so that these mappings stay here: in that
mode typer re-raises its (vendored) click usage exceptions instead of printing them.
"""
from __future__ import annotations

import importlib
import os
import sys

import typer

from rigpipe import __version__
from rigpipe.errors import InputError

PROG = "rigpipe"

app = typer.Typer(
    name=PROG,
    help=(
        "Gear test-rig measurement pipeline.\n\n"
        "Typical session:\n\n"
        "  rigpipe info rec.mcap     # what is inside, without decoding\n\n"
        "  rigpipe ingest rec.mcap   # decode, clean, store, derive TE, LOA acc.\n\n"
        "  rigpipe compare rec.mcap --model seed003_rig   # measured vs model\n\n"
        "Every command takes --help, --json (one JSON object on stdout) and\n"
        "--quiet (errors only). Exit codes: 0 ok, 2 input or usage error,\n"
        "3 a compare tolerance failed, 1 internal error."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        print(f"{PROG} {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(version: bool = typer.Option(False, "--version", "-V", is_eager=True, callback=_version,
                                       help="Print the version and exit.")) -> None:
    pass


# Command modules, each with register(app). Add yours here.
COMMAND_MODULES = [
    "rigpipe.cli.ingest",
    "rigpipe.cli.derive",
    "rigpipe.cli.sim",
    "rigpipe.cli.models",
    "rigpipe.cli.synth",
    "rigpipe.cli.compare",
    "rigpipe.cli.can",
    "rigpipe.cli.record",
    "rigpipe.cli.plot",
    "rigpipe.cli.export",
    "rigpipe.cli.campaign",
]


def _register_all() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(app)


_register_all()


def _click_classes(name: str) -> tuple[type, ...]:
    """``name`` (e.g. "UsageError") from typer's vendored click and, if loaded, the click package.

    typer >= 0.2x ships its own copy of click (``typer._click``); older typer uses click itself.
    The external click is only looked up when already imported: otherwise nothing can raise its
    exceptions, and importing it would cost start-up time.
    """
    out = []
    for mod in ("typer.exceptions", "typer._click.exceptions", "click.exceptions"):
        m = sys.modules.get(mod)
        if m is not None and isinstance(getattr(m, name, None), type):
            out.append(getattr(m, name))
    return tuple(out)


def _context_of(exc: BaseException):
    """The click context of a usage error; the parser raises some (an option missing its value)
    without one, so then the innermost context being built when it was raised."""
    ctx = getattr(exc, "ctx", None)
    tb = exc.__traceback__
    while tb is not None:  # the innermost frame holding a context wins
        c = tb.tb_frame.f_locals.get("ctx")
        if getattr(exc, "ctx", None) is None and hasattr(c, "command_path"):
            ctx = c
        tb = tb.tb_next
    return ctx


def _usage_error(exc: BaseException) -> int:
    """Report a click/typer usage exception: help (no arguments) or one error line plus the hint."""
    ctx = _context_of(exc)
    if type(exc).__name__ == "NoArgsIsHelpError":
        # typer's rich help printed itself (stdout) while raising; plain click puts it in the message
        text = exc.format_message().strip() if hasattr(exc, "format_message") else ""
        if text:
            sys.stdout.write(text + "\n")
        return 2
    msg = exc.format_message() if hasattr(exc, "format_message") else str(exc)
    msg = " ".join(msg.split())  # one line, whatever click put in it
    path = ctx.command_path if ctx is not None else PROG
    sys.stderr.write(f"error: {msg}\ntry '{path} --help'\n")
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point with rigpipe's exit-code contract (0 ok, 2 input/usage error, 3 tolerance, 1 internal)."""
    try:
        rv = app(args=argv, prog_name=PROG, standalone_mode=False)
        if isinstance(rv, int) and not isinstance(rv, bool):
            return rv
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - classified below; the rest is the internal error path
        if isinstance(exc, _click_classes("Exit")):  # typer.Exit(n) outside typer's own handling
            return int(exc.exit_code or 0)
        if isinstance(exc, _click_classes("UsageError")):
            return _usage_error(exc)
        if isinstance(exc, _click_classes("ClickException")):  # shown to the user by design
            print(f"error: {' '.join(exc.format_message().split())}", file=sys.stderr)
            return 2
        if isinstance(exc, _click_classes("Abort")):
            print("aborted", file=sys.stderr)
            return 130
        if os.environ.get("RIGPIPE_DEBUG"):
            raise
        print(f"internal error: {type(exc).__name__}: {exc} (set RIGPIPE_DEBUG=1 for a traceback)",
              file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
