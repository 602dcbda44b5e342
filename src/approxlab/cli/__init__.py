"""The ``approxlab`` command: thin wrappers that parse, call the library and print.

Each command lives in its own module here and exposes ``register(app)``; add a module's name to
``COMMAND_MODULES`` to mount it. The command modules import only typer and the standard library
at module level (the library is imported inside each command), so ``--help`` and a usage error
answer without loading numba, scipy, dask or matplotlib.

:func:`main` is the one front door: every input error (:class:`approxlab.errors.ApproxlabError`,
a usage error, an unreadable or unwritable path, an allocation that cannot fit) becomes one line
``error: ...`` on stderr and exit code 2; Ctrl-C and SIGTERM print one line saying what was kept
and how to resume (:mod:`approxlab.cli.interrupt`), and exit 130 and 143.
"""

from __future__ import annotations

import importlib
import re
import sys

import typer
from typer._click import exceptions as click  # typer's own (vendored) click

from ..atomic import release_final_hold
from ..errors import ApproxlabError
from . import interrupt
from .help_option import HELP_OPTION

COMMAND_MODULES = [
    "acquire",
    "run",
    "runs",
    "fit",
    "discover",
    "export",
    "validate",
    "merl",
    "view",
    "fit_curve",
]

#: Every command and group accepts -h as well as --help.
CONTEXT = {"help_option_names": ["-h", "--help"]}

app = typer.Typer(
    name="approxlab",
    help="Fit cheap, validated approximations of expensive rendering functions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings=CONTEXT,
    rich_markup_mode=None,
)


def _version(value: bool) -> None:
    if value:
        from .. import __version__

        typer.echo(f"approxlab {__version__}")
        raise typer.Exit()


@app.callback(add_help_option=False)
def _root(
    help_: bool = HELP_OPTION,
    version: bool = typer.Option(
        False,
        "--version",
        help="Print the version and exit.",
        callback=_version,
        is_eager=True,
    ),
) -> None:
    """approxlab: acquire -> visualize -> model -> fit -> validate."""


for _name in COMMAND_MODULES:
    importlib.import_module(f"{__name__}.{_name}").register(app)


def fail(message: str, code: int = 2) -> None:
    """Print a one-line error and exit (used by commands for their own checks)."""
    line = " ".join(str(message).split())  # one line, whatever the library's message held
    typer.secho(f"error: {line}", err=True, fg=typer.colors.RED)
    raise SystemExit(code)


_NEGATIVE = re.compile(r"^-\d+(\.\d*)?$")


def _usage_message(exc: click.UsageError) -> str:
    """Click's message, with the command named and a negative number explained."""
    if isinstance(exc, click.NoSuchOption) and _NEGATIVE.match(exc.option_name):
        message = (
            f"got {exc.option_name}, which reads as an option: negative numbers are not "
            "allowed here"
        )
    else:
        message = exc.format_message()
    command = exc.ctx.command_path if exc.ctx is not None else "approxlab"
    return f"{command}: {message} (see `{command} --help`)"


def _os_message(exc: OSError) -> str:
    what = exc.strerror or type(exc).__name__
    return f"{what}: {exc.filename}" if exc.filename else f"{what}: {exc}"


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script; never shows a traceback for bad input."""
    args = sys.argv[1:] if argv is None else list(argv)
    interrupt.begin(args)
    code: object = 0
    try:
        with interrupt.handle_sigterm():
            code = app(args=args, standalone_mode=False, prog_name="approxlab")
    except click.NoArgsIsHelpError as exc:  # a bare group: its help, as click shows it
        typer.echo(exc.ctx.get_help() if exc.ctx is not None else "")
        code = 2
    except click.UsageError as exc:
        fail(_usage_message(exc))
    except typer.Abort:  # EOF at a prompt
        code = 130
    except ApproxlabError as exc:
        fail(str(exc))
    except MemoryError as exc:
        fail(f"out of memory: {exc or 'an allocation failed'}")
    except OSError as exc:
        fail(_os_message(exc))
    except KeyboardInterrupt as exc:  # outside the command (typer turns those into exit 130)
        code = -1 if isinstance(exc, interrupt.Terminated) else 130
    except Exception:
        if not interrupt.signalled():
            raise
        # raised while a Ctrl-C unwound the command (a C extension whose import the signal cut
        # short fails with ImportError): the interrupt is what happened, reported below
    finally:
        if interrupt.signalled() or code in (-1, 130):
            # typer turns an interrupt inside a command into exit code 130 without a word
            code = interrupt.report(interrupt.Terminated() if code == -1 else None)
        release_final_hold()  # the command's last writes held Ctrl-C until its end
        interrupt.end()
    raise SystemExit(code or 0)  # as click's standalone mode does, success included
